"""The short summary of a run that ``swarm run`` prints at its end.

Besides the numbers of the swarm it tells, when they apply, a tracking run's result
(RMSE moving vs stationary) and a fault run's story (who left, when, when the
survivors' consensus and optimality recovered, the messages lost); an optimality error
at round-off level is printed as such, and a run that never reached 1e-6 says so. The
steps to 1e-6 are the first crossing and, when the error went back up, the step it
settled from (``settled_steps_to_1e-6``), both labelled.
"""

import sys

from agents.results.summary import build_summary

__all__ = ["ROUND_OFF", "format_error", "format_summary", "print_summary", "summary_lines"]

#: An optimality error within this many times the lower bound of zero is round-off.
ROUND_OFF = 1e-12
#: The threshold of ``steps_to_1e-6`` (:data:`agents.results.summary.CONVERGED`), as written.
CONVERGED_TEXT = "1e-6"


def _fmt(value, spec=".3g"):
    return "n/a" if value is None else format(value, spec)


def format_error(value, bound):
    """Return an optimality error for people: ``0 (round-off)`` when it is within round-off of 0.

    >>> format_error(-7.11e-15, 4.5)
    '0 (round-off)'
    >>> format_error(0.0123, 4.5)
    '0.0123'
    """
    if value is None:
        return "n/a"
    if abs(value) <= ROUND_OFF * max(abs(bound), 1.0):
        return "0 (round-off)"
    return format(value, ".3g")


def _angles_text(final):
    angles, stats = final.get("angles_deg"), final.get("angle_stats")
    if angles is not None:
        return " ".join(_fmt(a, ".2f") for a in angles)
    if stats is None or not stats.get("pairs"):
        return "n/a"
    mean = "" if stats.get("mean") is None else f", mean {stats['mean']:.2f}"
    return f"{stats['pairs']} pairs, from {stats['min']:.2f} to {stats['max']:.2f}{mean}"


def _steps_text(block):
    """``k`` or, when the error went back above 1e-6 after its first crossing, ``k first, j settled``.

    >>> _steps_text({"steps_to_1e-6": 767, "settled_steps_to_1e-6": 1600})
    '767 first, 1600 settled'
    >>> _steps_text({"steps_to_1e-6": 668, "settled_steps_to_1e-6": 668})
    '668'
    """
    k, settled = block.get("steps_to_1e-6"), block.get("settled_steps_to_1e-6", block.get("steps_to_1e-6"))
    if k is None or settled == k:
        return _fmt(k, "d")
    return f"{k} first, {_fmt(settled, 'd')} settled"


def _convergence_line(s):
    k = s["steps_to_1e-6"]
    wall = _fmt(s["timing"].get("wall_s"), ".2f")
    if k is None and s["status"] == "completed":
        told = f"  did not reach {CONVERGED_TEXT} in {s['steps']} steps"
    else:
        told = f"  steps to {CONVERGED_TEXT}: {_steps_text(s)}"
    return told + f" (baseline {_steps_text(s['baseline'])}), {s['steps']} steps in {wall} s"


def _tracking_lines(block):
    runs = [(label, block.get(label)) for label in ("moving", "stationary", "all_to_all")]
    parts = [f"{label} {_fmt(run.get('rmse'))}" for label, run in runs if isinstance(run, dict)]
    return [f"  tracking RMSE: {', '.join(parts)}"] if parts else []


def _lost_line(block):
    """The messages a fault run lost or dropped, by reason, from its ``faults.dropped``."""
    dropped = {k: v for k, v in (block.get("dropped") or {}).items() if isinstance(v, int) and v}
    if not dropped:
        return ["  messages: none lost"] if (block.get("injected") or {}).get("loss") else []
    return ["  messages: " + ", ".join(f"{v} {k}" for k, v in sorted(dropped.items()))]


def _optimality_line(s, after):
    """When the survivors' optimality error settled at or below 1e-6, against the last departure."""
    settled = s.get("settled_steps_to_1e-6")
    if settled is None:
        return f"  optimality not recovered: the survivors' error did not settle at or below {CONVERGED_TEXT}"
    when = f"{settled - after} steps after step {after}" if settled >= after else f"through step {after}"
    return f"  optimality recovered: the survivors' error at or below {CONVERGED_TEXT} from step {settled} on ({when})"


def _faults_lines(block, final, n, s=None):
    departed = block.get("departed") or []
    if not departed:
        lines = ["  faults: nobody left the run"] if block.get("injected", {}).get("crashes") else []
        return lines + _lost_line(block)
    who = ", ".join(f"agent {d['agent']} ({d.get('cause', 'left')}) at step {d['step']}" for d in departed)
    lines = [f"  faults: {who}; {final.get('n', n)} survivors of {n}"]
    for r in block.get("rejoined") or []:
        took = "" if r.get("detection_s") is None else f" ({r['detection_s']:.2f} s to its re-admission)"
        lines.append(f"  rejoined: agent {r['agent']} from step {r['step']}{took}")
    recovered = block.get("recovered_step")
    lines.append(f"  recovered: consensus error below 1e-6 from step {recovered} on" if recovered is not None
                 else "  not recovered: the survivors' consensus error did not stay below 1e-6")
    if s is not None and s.get("status") != "failed":
        lines.append(_optimality_line(s, max(d["step"] for d in departed)))
    return lines + _lost_line(block)


def summary_lines(s, out):
    """Return the lines of the console summary of a summary dict (:func:`build_summary`)."""
    final = s["final"] or {}
    mode = "all-to-all" if s["network"] is None else (
        f"{s['network']['graph']} graph, {s['network']['rounds_per_step']} round(s)/step")
    if s["network"] is not None and s["network"].get("links") == "range":
        net = s["network"]
        mode += f", range links: {net['edges_min']} to {net['edges_max']}, {net['edge_changes']} changes"
    bound = final.get("lower_bound", s["lower_bound"])
    lines = [
        f"{s['scenario']} [{s['engine']}, {mode}]: {s['status']}" + (f" ({s['reason']})" if s["reason"] else ""),
        f"  optimality error {format_error(final.get('optimality_error'), bound)}"
        f"  (lower bound {bound:.6g}, k0 = {final.get('k0', s['k0'])}"
        + (f", {final['n']} survivors of {s['n']}" if final.get("n", s["n"]) != s["n"] else "") + "),"
        f"  V_E {_fmt(final.get('constraint_residual'))}",
        f"  angles at the target (deg): {_angles_text(final)}",
        f"  consensus error {_fmt(final.get('consensus_error'))}",
        _convergence_line(s),
    ]
    if isinstance(s.get("tracking"), dict):
        lines += _tracking_lines(s["tracking"])
    if isinstance(s.get("faults"), dict):
        lines += _faults_lines(s["faults"], final, s["n"], s)
    lines.append(f"  results: {out}")
    return lines


def print_summary(result, out, file=None, *, summary=None):
    """Print a short human summary of a run and where its results are.

    ``summary`` may pass in the run's summary dict when it is already built.
    """
    s = summary if summary is not None else build_summary(result)
    print(format_summary(s, out), file=file or sys.stdout)


def format_summary(s, out):
    """Return the text :func:`print_summary` prints for a summary dict ``s`` (as in summary.json)."""
    return "\n".join(summary_lines(s, out))
