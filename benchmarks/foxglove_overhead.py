"""What the live Foxglove server costs a run: rounds/s of ``swarm run`` with and without ``--foxglove``.

For each scenario the same run is made alternately without and with ``--foxglove`` (a client
speaking the Foxglove WebSocket protocol subscribed to every channel the whole time, as the
Foxglove app would), ``--repeat`` pairs (every other one with ``--foxglove`` first, so that a
load that drifts favours neither); rounds/s is the monitor's ``timing.rounds_per_s``. Reported: the median of each, the median of the per-pair ratios (with / without), which
compares runs made under the same load, the messages the client received, the CPU of the
server's own process (``timing.foxglove_cpu_s``, imports included; ``timing.foxglove_follow_cpu_s``,
the part once it serves) with that part's share of one core over the run, and the monitor's
CPU without and with ``--foxglove`` (``timing.monitor_cpu_s``: with it the monitor also
publishes the snapshots the server follows) and the part it spent on them
(``timing.snapshot_cpu_s``).

Usage::

    python benchmarks/foxglove_overhead.py                  # default scenario and cycle of 20, 4 pairs
    python benchmarks/foxglove_overhead.py --repeat 5 --json out.json
"""

import json
import os
import statistics
import sys
import time

from pairs import interleave, measure_all, parse_args, run_with_client, save


def _client(url, stop, counts):
    """Subscribe to every advertised channel at ``url`` and count what arrives until ``stop``."""
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    try:
        with connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=30, max_size=None) as ws:
            while not stop.is_set():
                try:
                    frame = ws.recv(timeout=0.2)
                except TimeoutError:
                    continue
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    if msg.get("op") == "advertise":
                        subs = [{"id": c["id"], "channelId": c["id"]} for c in msg["channels"]]
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                else:
                    counts["messages"] += 1
                    counts["bytes"] += len(frame)
    except (OSError, ConnectionClosed):
        pass


def run_once(scenario, out, *, live, timeout_s=600):
    """Run ``scenario`` once; return its summary's figures (and the client's counts with --foxglove)."""
    args = ["run", scenario, "--out", out, "--no-plots"] + (["--foxglove", "--foxglove-port", "0"] if live else ["--quiet"])
    counts = {"messages": 0, "bytes": 0}
    timing = run_with_client(args, out, r"(ws://127\.0\.0\.1:\d+)" if live else None, _client, counts,
                             timeout_s)["timing"]
    figures = {"rounds_per_s": timing["rounds_per_s"], "wall_s": timing["wall_s"],
               "monitor_cpu_s": timing["monitor_cpu_s"]}
    if live:
        figures.update(counts, foxglove_cpu_s=timing["foxglove_cpu_s"], follow_cpu_s=timing["foxglove_follow_cpu_s"],
                       launch_to_end_s=timing["launch_to_end_s"], snapshot_cpu_s=timing["snapshot_cpu_s"])
    return figures


def measure(label, scenario, repeat):
    """Return the figures of ``repeat`` interleaved pairs of runs of ``scenario``."""
    res = interleave(label, scenario, repeat, lambda sc, out, on: run_once(sc, out, live=on), "--foxglove",
                     names=("plain", "live"))
    live = [p["live"] for p in res["pairs"]]
    res.update(median_messages=statistics.median(f["messages"] for f in live),
               median_server_cpu_s=statistics.median(f["foxglove_cpu_s"] for f in live),
               median_follow_cpu_s=statistics.median(f["follow_cpu_s"] for f in live),
               median_core_share=statistics.median(f["follow_cpu_s"] / f["wall_s"] for f in live),
               median_monitor_cpu_s_without=statistics.median(p["plain"]["monitor_cpu_s"] for p in res["pairs"]),
               median_monitor_cpu_s_with=statistics.median(f["monitor_cpu_s"] for f in live),
               median_snapshot_cpu_s=statistics.median(f["snapshot_cpu_s"] for f in live))
    return res


def main(argv=None):
    args = parse_args(__doc__, argv, repeat=4)
    load_before = os.getloadavg()[0]
    results = measure_all(args, measure)
    columns = (("without", "{median_without:.0f}/s"), ("with --foxglove", "{median_with:.0f}/s"),
               ("ratio", "{median_ratio:.3f}"), ("messages", "{median_messages:.0f}"),
               ("server CPU", "{median_server_cpu_s:.2f} s"), ("following", "{median_follow_cpu_s:.2f} s"),
               ("of a core", "{share:.1f} %"), ("monitor CPU w/o", "{median_monitor_cpu_s_without:.2f} s"),
               ("monitor CPU with", "{median_monitor_cpu_s_with:.2f} s"), ("snapshots", "{median_snapshot_cpu_s:.3f} s"))
    print(f"{'scenario':34s}" + "".join(f" {name:>16s}" for name, _ in columns))
    for res in results:
        print(f"{res['scenario']:34s}" + "".join(f" {fmt.format(share=100 * res['median_core_share'], **res):>16s}"
                                                 for _, fmt in columns))
    note = ("medians of {n}: rounds/s; ratio of the per-pair rounds/s with/without; messages the client received; "
            "the server process's CPU (timing.foxglove_cpu_s), the part after it served (imports and set-up "
            "excluded: timing.foxglove_follow_cpu_s) and that part's share of one core over the run's wall_s; the "
            "monitor's CPU to the end of the collection without and with --foxglove (timing.monitor_cpu_s) and the part "
            "it spent on the snapshots (timing.snapshot_cpu_s); {when}, "
            "load average {before:.1f} before, {after:.1f} after")
    print("(" + note.format(n=args.repeat, when=time.strftime("%Y-%m-%d %H:%M"), before=load_before,
                            after=os.getloadavg()[0]) + ")")
    save(results, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
