"""swarm show, compare and animate on real results folders (completed, failed, interrupted, tracking)."""

import csv
import io
import json
import shutil

import numpy as np
import pytest

from agents.cli import main
from agents.engines.reference import run_reference
from agents.results.folder import write_results
from agents.results.runresult import RunResult
from agents.view.animate import frame_steps
from scenarios import load_scenario
from swarm_util import swarm

pytestmark = pytest.mark.slow  # a dozen reference runs, GIFs and one MP4: ~15-40 s on 2 busy cores


def _run(capsys, *argv):
    """Return (exit code, stdout, stderr) of ``swarm ARGV`` run in this interpreter."""
    code = main(list(map(str, argv)))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    """Results folders written by ``swarm run --engine reference`` (and one interrupted by hand)."""
    root = tmp_path_factory.mktemp("runs")
    made, printed = {}, {}
    runs = {
        "ring": ("swarm-ellipse-path-2d", ["control.steps=150"]),
        "kill": ("faults-cycle10-kill", ["control.steps=200"]),
        "track": ("paper-tracking", ["tracking.duration=4.0"]),
        "failed": ("fig4b-ellipse-2d-n3", ["control.step=50"]),
    }
    for name, (scenario, sets) in runs.items():
        out = io.StringIO()
        args = ["run", scenario, "--engine", "reference", "--out", str(root / name), "--no-plots"]
        for s in sets:
            args += ["--set", s]
        import contextlib

        with contextlib.redirect_stdout(out):
            code = main(args)
        assert code == (1 if name == "failed" else 0), out.getvalue()
        made[name], printed[name] = root / name, out.getvalue()
    # Interrupted runs: the reference engine cannot be stopped half-way, so these are the
    # folders the writer makes of a run cut short (as the processes engine hands them over).
    sc = load_scenario("fig5b-altitude-3d-n4", ['network.graph="cycle"'])
    short = run_reference(load_scenario("fig5b-altitude-3d-n4", ['network.graph="cycle"', "control.steps=30"]))
    made["interrupted"] = write_results(RunResult(sc, "processes", short.swarm, short.baseline, "interrupted",
                                                  "interrupted by the user", {"wall_s": 0.5}),
                                        root / "interrupted", plots=False)
    made["empty"] = write_results(RunResult(sc, "processes", None, None, "interrupted",
                                            "interrupted by the user", {"wall_s": 0.1}), root / "empty", plots=False)
    return made, printed


def _summary(path):
    return json.loads((path / "summary.json").read_text())


# -- show -------------------------------------------------------------------------------
@pytest.mark.parametrize("name, code", [("ring", 0), ("kill", 0), ("track", 0), ("failed", 1)])
def test_show_prints_what_swarm_run_printed(folders, capsys, name, code):
    made, printed = folders
    got = _run(capsys, "show", made[name])
    assert got == (code, printed[name], "")


def test_show_an_interrupted_run_and_the_raw_summary(folders, capsys):
    made, _ = folders
    code, out, err = _run(capsys, "show", made["interrupted"])
    assert code == 130 and err == ""
    assert out.splitlines()[0] == "fig5b-altitude-3d-n4 [processes, cycle graph, 1 round(s)/step]: interrupted (interrupted by the user)"
    assert "30 steps in 0.50 s" in out
    code, out, _ = _run(capsys, "show", made["empty"])
    assert code == 130 and "optimality error n/a" in out
    code, out, _ = _run(capsys, "show", "--json", made["failed"])
    assert code == 1 and json.loads(out) == _summary(made["failed"])


def test_bad_run_dirs_are_one_line_exit_2(folders, tmp_path, capsys):
    made, _ = folders
    (tmp_path / "plain.txt").write_text("x")
    (tmp_path / "empty").mkdir()
    broken = tmp_path / "broken"
    shutil.copytree(made["ring"], broken)
    (broken / "summary.json").write_text("{not json")
    cases = {tmp_path / "missing": "no such folder", tmp_path / "plain.txt": "not a folder",
             tmp_path / "empty": "no summary.json", broken: "summary.json is not readable JSON"}
    for command in ("show", "animate", "compare"):
        for path, words in cases.items():
            code, out, err = _run(capsys, command, path)
            assert code == 2 and out == "", (command, path)
            assert err.count("\n") == 1 and err.startswith("swarm: error: ") and words in err, err
    # Through a fresh interpreter too: one line, no traceback.
    proc = swarm("show", tmp_path / "empty", timeout=60)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr


# -- compare ----------------------------------------------------------------------------
def test_compare_writes_the_table_and_the_figure(folders, tmp_path, capsys, monkeypatch):
    made, _ = folders
    names = ["ring", "kill", "track", "failed", "interrupted", "empty"]
    monkeypatch.chdir(tmp_path)
    code, out, err = _run(capsys, "compare", *(made[n] for n in names))
    assert code == 0 and err == ""
    assert out.splitlines()[-1] == f"wrote {tmp_path / 'compare.csv'}, {tmp_path / 'compare.png'}"
    assert (tmp_path / "compare.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with open(tmp_path / "compare.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["run"] for r in rows] == names
    for row, name in zip(rows, names):
        s = _summary(made[name])
        final, net = s["final"] or {}, s["network"] or {}
        assert row["status"] == s["status"] and row["engine"] == s["engine"] and row["n"] == str(s["n"])
        assert row["graph"] == net.get("graph", "all-to-all") and row["estimator"] == (net.get("estimator") or "")
        assert row["steps_to_1e-6"] == ("" if s["steps_to_1e-6"] is None else str(s["steps_to_1e-6"]))
        for col, value in (("final_optimality_error", final.get("optimality_error")),
                           ("final_consensus_error", final.get("consensus_error")),
                           ("wall_s", s["timing"]["wall_s"])):
            assert (row[col] == "") if value is None else float(row[col]) == value
    assert rows[1]["estimator"] == "flow" and rows[1]["m"] == "4" and rows[2]["graph"] == "all-to-all"
    table = out.splitlines()
    assert table[0].split()[:3] == ["run", "engine", "graph"] and len(table) == 1 + len(names) + 1
    assert "interrupted" in table[5] and "failed" in table[4]


def test_compare_out_folder_and_no_plots(folders, tmp_path, capsys):
    made, _ = folders
    code, out, _ = _run(capsys, "compare", made["ring"], made["kill"], "--out", tmp_path / "cmp", "--no-plots")
    assert code == 0 and (tmp_path / "cmp" / "compare.csv").exists() and not (tmp_path / "cmp" / "compare.png").exists()
    code, _, err = _run(capsys, "compare", made["ring"], tmp_path / "nowhere", "--out", tmp_path / "cmp2")
    assert code == 2 and "nowhere: no such folder" in err and not (tmp_path / "cmp2").exists()


# -- animate ----------------------------------------------------------------------------
def test_frame_steps_keep_the_ends_and_spread_evenly():
    assert frame_steps(5, 10).tolist() == [0, 1, 2, 3, 4, 5]
    assert frame_steps(100, 5).tolist() == [0, 25, 50, 75, 100]
    steps = frame_steps(9999, 240)
    assert len(steps) == 240 and steps[0] == 0 and steps[-1] == 9999 and np.ptp(np.diff(steps)) <= 1
    with pytest.raises(ValueError):
        frame_steps(10, 0)


def _gif_frames(path):
    from PIL import Image

    with Image.open(path) as im:
        frames = []
        for k in range(im.n_frames):
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB"), dtype=float))
    return frames


@pytest.mark.parametrize("name", ["ring", "kill", "failed", "interrupted"])
def test_animate_writes_a_gif_of_the_run(folders, tmp_path, capsys, name):
    made, _ = folders
    out = tmp_path / f"{name}.gif"
    code, stdout, err = _run(capsys, "animate", made[name], "--out", out, "--frames", 8, "--fps", 10)
    assert code == 0, err
    frames = _gif_frames(out)
    steps = _summary(made[name])["steps"]
    assert len(frames) == min(8, steps + 1) and stdout.strip() == f"wrote {out} ({len(frames)} frames at 10 fps)"
    assert all(f.std() > 10 for f in frames)  # not blank
    assert np.abs(frames[0] - frames[-1]).mean() > 0.1  # it moves (the clock at least)
    if name in ("failed", "interrupted"):
        assert err.startswith(f"swarm animate: the run's status is {_summary(made[name])['status']} (")
    else:
        assert err == ""


def test_animate_default_name_mp4_and_refusals(folders, tmp_path, capsys):
    made, _ = folders
    copy = tmp_path / "ring"
    shutil.copytree(made["ring"], copy)
    assert _run(capsys, "animate", copy, "--frames", 3)[0] == 0 and (copy / "trajectory.gif").exists()
    from matplotlib import animation

    mp4 = tmp_path / "track.mp4"
    code, _, err = _run(capsys, "animate", made["track"], "--out", mp4, "--frames", 6)
    if animation.writers.is_available("ffmpeg"):
        assert code == 0 and mp4.read_bytes()[4:8] == b"ftyp"
    else:
        assert code == 2 and "needs ffmpeg" in err
    for args, words in ((["--out", tmp_path / "x.avi"], "expected a .gif or .mp4"),
                        (["--fps", "0"], "--fps 0"), (["--frames", "0"], "--frames 0"),
                        (["--out", tmp_path / "no" / "x.gif"], "does not exist")):
        code, _, err = _run(capsys, "animate", made["ring"], *args)
        assert code == 2 and words in err and err.count("\n") == 1, err
    code, _, err = _run(capsys, "animate", made["empty"], "--out", tmp_path / "e.gif")
    assert code == 1 and "recorded no placement" in err and not (tmp_path / "e.gif").exists()
