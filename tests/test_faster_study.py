"""benchmarks/faster_study.py: the study's rows, table and figure from sweep folders (hand-made here)."""

import csv
import json
import sys
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))

from faster_study import main, markdown, read_sweep  # noqa: E402

COLUMNS = ["network.graph", "network.estimator", "network.weights", "status", "reason", "n", "steps",
           "steps_to_1e-6", "baseline_steps_to_1e-6", "rho", "run"]


def _sweep(tmp_path):
    folder = tmp_path / "sweep"
    rows = [("cycle", "finite_time", "metropolis", "completed", "", "10", "183", "130", "129", "0.87", 5),
            ("cycle", "dac", "optimal", "completed", "", "10", "3000", "", "129", "0.83", 1),
            ("path", "finite_time", "metropolis", "invalid", "network.estimator: 'finite_time' is limited to 500 "
             "sensors, got n = 1000", "", "", "", "", "", None)]
    with open(folder.mkdir() or folder / "sweep.csv", "w", newline="") as fh:
        out = csv.writer(fh)
        out.writerow(COLUMNS)
        for k, (*values, m) in enumerate(rows):
            run = ""
            if m is not None:
                run = folder / "runs" / str(k)
                run.mkdir(parents=True)
                (run / "summary.json").write_text(json.dumps({"engine": "reference",
                                                              "network": {"rounds_per_step": m}}))
            out.writerow([*values, str(run)])
    return folder


def test_rows_count_rounds_and_messages_and_fill_in_the_sweep_s_n(tmp_path):
    rows = read_sweep(_sweep(tmp_path))
    ft, dac, refused = rows
    # 130 steps of K = 5 rounds; a round is one message per agent (n = 10)
    assert (ft["rounds_to_1e-6"], ft["messages_to_1e-6"], ft["ratio"]) == (650, 6500, round(130 / 129, 3))
    assert dac["status"] == "not converged" and dac["rounds_to_1e-6"] is None
    assert refused["n"] == 10 and refused["status"] == "invalid"
    table = markdown(rows)
    assert "| 10 | cycle | 0.87000 | 129 |" in table and "130 (1.01×) / 650" in table
    assert "refused: over 500 sensors" in table and "not converged" in table


def test_main_writes_the_csv_and_the_figure(tmp_path, capsys):
    folder = _sweep(tmp_path)
    assert main([str(folder), "--csv", str(tmp_path / "s.csv"), "--png", str(tmp_path / "s.png")]) == 0
    with open(tmp_path / "s.csv", newline="") as fh:
        got = list(csv.DictReader(fh))
    assert [r["rounds_to_1e-6"] for r in got] == ["650", "", ""]
    assert (tmp_path / "s.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "| n | graph |" in capsys.readouterr().out
