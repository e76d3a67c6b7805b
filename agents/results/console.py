"""The short summary of a run that ``swarm run`` prints at its end."""

import sys

from agents.results.summary import build_summary

__all__ = ["print_summary"]

#: Beyond this many sensor pairs the summary gives the range of the angles only.
MAX_ANGLES_SHOWN = 10


def _fmt(value, spec=".3g"):
    return "n/a" if value is None else format(value, spec)


def print_summary(result, out, file=None):
    """Print a short human summary of a run and where its results are."""
    s = build_summary(result)
    final, base = s["final"] or {}, s["baseline"]
    mode = "all-to-all" if s["network"] is None else (
        f"{s['network']['graph']} graph, {s['network']['rounds_per_step']} round(s)/step")
    angles = final.get("angles_deg")
    if angles is not None and len(angles) > MAX_ANGLES_SHOWN:
        angles_text = f"{len(angles)} pairs, from {min(angles):.2f} to {max(angles):.2f}"
    else:
        angles_text = "n/a" if angles is None else " ".join(_fmt(a, ".2f") for a in angles)
    lines = [
        f"{s['scenario']} [{s['engine']}, {mode}]: {s['status']}"
        + (f" ({s['reason']})" if s["reason"] else ""),
        f"  optimality error {_fmt(final.get('optimality_error'))}"
        f"  (lower bound {final.get('lower_bound', s['lower_bound']):.6g}, k0 = {final.get('k0', s['k0'])}"
        + (f", {final['n']} survivors of {s['n']}" if final.get("n", s["n"]) != s["n"] else "") + "),"
        f"  V_E {_fmt(final.get('constraint_residual'))}",
        f"  angles at the target (deg): {angles_text}",
        f"  consensus error {_fmt(final.get('consensus_error'))}",
        f"  steps to 1e-6: {_fmt(s['steps_to_1e-6'], 'd')} (baseline {_fmt(base['steps_to_1e-6'], 'd')}),"
        f" {s['steps']} steps in {_fmt(s['timing'].get('wall_s'), '.2f')} s",
        f"  results: {out}",
    ]
    print("\n".join(lines), file=file or sys.stdout)
