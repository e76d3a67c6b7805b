"""The study of the faster estimators (docs/estimators.md, "Faster consensus"): table and figure from sweeps.

Each SWEEP folder is a ``swarm sweep`` of ``benchmarks/faster_study.toml`` over
``network.graph``, ``network.estimator`` and ``network.weights`` at one n; this script
joins their ``sweep.csv`` rows with each run's ``summary.json`` (the rounds a step took,
the graph's edge count) and writes

* ``--csv``: one row per run: n, graph, estimator, weights, status, steps to 1e-6, the
  all-to-all steps, their ratio, rounds a step, rounds and messages to 1e-6 (a message:
  one agent's STATE of a round, delivered to each neighbour: n a round), the momentum;
* ``--png``: steps to 1e-6 against the all-to-all law (top) and rounds to 1e-6 (bottom),
  one panel per n, bars grouped by graph;
* the markdown table of docs/estimators.md on stdout.

    python benchmarks/faster_study.py sweeps/f10 sweeps/f100 --csv faster-study.csv --png faster-study.png
"""

import argparse
import csv
import json
import math
import sys
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import NullFormatter, NullLocator

GRAPHS = ("cycle", "path", "grid", "random_geometric")
#: (label, estimator, weights) of the estimators compared, in the order drawn.
SERIES = (("dac", "dac", "metropolis"), ("dac + optimal", "dac", "optimal"),
          ("accelerated", "accelerated", "metropolis"), ("accelerated + optimal", "accelerated", "optimal"),
          ("finite_time", "finite_time", "metropolis"))
COLOURS = ("#9e9e9e", "#5d5d5d", "#1f77b4", "#0b3d91", "#d95f02")
FIELDS = ("n", "graph", "estimator", "weights", "engine", "status", "steps_to_1e-6", "all_to_all_steps",
          "ratio", "rounds_per_step", "rounds_to_1e-6", "messages_to_1e-6", "rho", "momentum", "reason")


def read_sweep(folder):
    """Return the rows of one sweep folder, each joined with its run's summary."""
    out = []
    with open(Path(folder) / "sweep.csv", newline="") as fh:
        for row in csv.DictReader(fh):
            summary = {}
            if row.get("run") and (Path(row["run"]) / "summary.json").exists():
                summary = json.loads((Path(row["run"]) / "summary.json").read_text())
            out.append(_row(row, summary))
    sizes = {r["n"] for r in out if r["n"]}
    if len(sizes) == 1:  # a row the loader refused has no n: the sweep's
        (n,) = sizes
        for r in out:
            r["n"] = r["n"] or n
    return out


def _row(row, summary):
    net = summary.get("network", {})
    steps = int(row["steps_to_1e-6"]) if row.get("steps_to_1e-6") else None
    base = int(row["baseline_steps_to_1e-6"]) if row.get("baseline_steps_to_1e-6") else None
    m = net.get("rounds_per_step")
    n = int(row["n"]) if row.get("n") else None
    rounds = steps * m if steps is not None and m else None
    return {"n": n, "graph": row["network.graph"], "estimator": row["network.estimator"],
            "weights": row.get("network.weights", "metropolis"), "engine": summary.get("engine", ""),
            "status": row["status"] if steps is not None or row["status"] != "completed" else "not converged",
            "steps_to_1e-6": steps, "all_to_all_steps": base,
            "ratio": round(steps / base, 3) if steps and base else None, "rounds_per_step": m,
            "rounds_to_1e-6": rounds, "messages_to_1e-6": rounds * n if rounds is not None else None,
            "rho": float(row["rho"]) if row.get("rho") else None, "momentum": net.get("momentum"),
            "reason": row.get("reason", "")}


def find(rows, n, graph, estimator, weights):
    """Return the row of one run (a run an engine did before one it refused), or None."""
    found = [r for r in rows if (r["n"], r["graph"], r["estimator"], r["weights"]) == (n, graph, estimator, weights)]
    found.sort(key=lambda r: (r["status"] == "invalid", r["steps_to_1e-6"] is None))
    return found[0] if found else None


def _cell(r):
    if r is None:
        return "not run"
    if r["status"] == "invalid":
        return "refused: over 500 sensors" if "limited to 500" in r["reason"] else "not run"
    if r["steps_to_1e-6"] is None:
        return r["status"] if r["status"] != "completed" else "not converged"
    return f"{r['steps_to_1e-6']} ({r['ratio']:.2f}×) / {r['rounds_to_1e-6']:,}"


def markdown(rows):
    """Return the table of docs/estimators.md: steps (ratio) / rounds to 1e-6 per graph, n and estimator."""
    lines = ["| n | graph | ρ (Metropolis) | all-to-all | " + " | ".join(s[0] for s in SERIES) + " |",
             "| ---: | --- | ---: | ---: | " + " | ".join("---" for _ in SERIES) + " |"]
    for n in sorted({r["n"] for r in rows if r["n"]}):
        for g in GRAPHS:
            found = [find(rows, n, g, e, w) for _, e, w in SERIES]
            if not any(found):
                continue
            rho = next((f"{r['rho']:.5f}" for r in found
                        if r and r["rho"] is not None and r["weights"] == "metropolis"), "–")
            base = next((r["all_to_all_steps"] for r in found if r and r["all_to_all_steps"]), "–")
            lines.append(f"| {n:,} | {g} | {rho} | {base} | "
                         + " | ".join(_cell(r) for r in found) + " |")
    return "\n".join(lines)


def _bars(top, bottom, rows, n):
    """Draw one n's bars (ratio on ``top``, rounds on ``bottom``); × or – where there is none."""
    width = 0.8 / len(SERIES)
    for k, (_, est, w) in enumerate(SERIES):
        for x, g in enumerate(GRAPHS):
            r = find(rows, n, g, est, w)
            pos = x - 0.4 + (k + 0.5) * width
            if r is None or r["steps_to_1e-6"] is None:
                mark = "–" if r is None or r["status"] == "invalid" else "×"
                for ax in (top, bottom):
                    ax.text(pos, 0.97, mark, ha="center", va="top", color=COLOURS[k], fontsize=12,
                            fontweight="bold", transform=ax.get_xaxis_transform())
                continue
            top.bar(pos, r["ratio"], width, color=COLOURS[k])
            bottom.bar(pos, r["rounds_to_1e-6"], width, color=COLOURS[k])


def _axes(top, bottom, rows, n):
    """Set one n's scales, limits, ticks and title."""
    ceiling = max([r["ratio"] for r in rows if r["n"] == n and r["ratio"]] + [2.0]) * 1.6
    top.axhline(1.0, color="black", lw=0.8, ls="--")
    top.set_yscale("log")
    top.set_ylim(0.5, ceiling)
    ticks = [t for t in (0.5, 0.75, 1, 1.5, 2, 3, 5, 7, 10, 15, 20) if t <= ceiling]
    top.set_yticks(ticks, [f"{t:g}×" for t in ticks])
    top.yaxis.set_minor_locator(NullLocator())
    top.set_title(f"n = {n:,}")
    bottom.set_yscale("log")
    bottom.set_ylim(top=max([r["rounds_to_1e-6"] for r in rows if r["n"] == n and r["rounds_to_1e-6"]]
                            + [10]) * 2.5)
    bottom.yaxis.set_minor_formatter(NullFormatter())
    for ax in (top, bottom):
        ax.set_xlim(-0.5, len(GRAPHS) - 0.5)
        ax.set_xticks(range(len(GRAPHS)), [g.replace("random_geometric", "random\ngeometric") for g in GRAPHS])


def draw(rows, path):
    """Draw the two-row figure (ratio of steps, rounds to 1e-6), one column per n, to ``path``."""
    ns = sorted({r["n"] for r in rows if r["n"]})
    fig = Figure(figsize=(4.6 * len(ns) + 1.0, 7.4), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, len(ns), squeeze=False)
    for col, n in enumerate(ns):
        _bars(axes[0][col], axes[1][col], rows, n)
        _axes(axes[0][col], axes[1][col], rows, n)
    axes[0][0].set_ylabel("steps to 1e-6 / all-to-all steps (log)")
    axes[1][0].set_ylabel("consensus rounds to 1e-6 (log)")
    handles = [Patch(color=c, label=s[0]) for c, s in zip(COLOURS, SERIES)]
    handles += [Line2D([], [], ls="", marker="x", color="black", label="× not converged"),
                Line2D([], [], ls="", marker="_", color="black", label="– not run or refused")]
    fig.legend(handles=handles, loc="outside lower center", ncol=3 if len(ns) < 3 else len(handles),
               frameon=False)
    fig.suptitle("Faster consensus: one round a step (finite_time: the graph's K rounds)", fontsize=11)
    fig.savefig(path)


def main(argv=None):
    """Read the sweeps, write the CSV and the figure, print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweeps", nargs="+")
    parser.add_argument("--csv")
    parser.add_argument("--png")
    args = parser.parse_args(argv)
    rows = [r for folder in args.sweeps for r in read_sweep(folder)]
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            writer = csv.DictWriter(fh, FIELDS)
            writer.writeheader()
            writer.writerows(rows)
    if args.png:
        draw(rows, args.png)
    print(markdown(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
