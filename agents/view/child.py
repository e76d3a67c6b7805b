"""The live view of ``swarm run --view`` as a process of its own (started by the launcher).

It serves on the listening socket the launcher bound (``--fd``), follows the run through the
router, and waits on stdin: one JSON line ``{"status": ..., "reason": ...}`` (or end of file,
e.g. when the launcher died) ends it; it then shows that status, lets the pages get the end,
and prints ``{"view_cpu_s": ...}`` (its own CPU seconds, every thread) on stdout.

Usage (normally started by :func:`agents.view.live.open_view`)::

    python -m agents.view.child SCENARIO --run-id R --connect ENDPOINT --fd N [--zenoh-config FILE]
"""

import argparse
import json
import resource
import signal
import socket
import sys

__all__ = ["main"]


def main(argv=None):
    """Entry point of ``python -m agents.view.child``; return the exit code."""
    from agents.view.live import serve
    from scenarios import load_scenario

    parser = argparse.ArgumentParser(prog="python -m agents.view.child")
    parser.add_argument("scenario")
    parser.add_argument("--run-id", required=True)
    parser.add_argument("--connect", required=True)
    parser.add_argument("--fd", type=int, required=True)
    parser.add_argument("--zenoh-config")
    args = parser.parse_args(argv)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the launcher ends it, with the run's status
    sock = socket.socket(fileno=args.fd)
    view = serve(load_scenario(args.scenario), args.run_id, args.connect, sock, zenoh_config=args.zenoh_config)
    line = sys.stdin.readline()
    try:
        end = json.loads(line) if line.strip() else {}
    except ValueError:
        end = {}
    view.close(end.get("status"), end.get("reason") or "")
    usage = resource.getrusage(resource.RUSAGE_SELF)
    print(json.dumps({"view_cpu_s": usage.ru_utime + usage.ru_stime}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
