"""The ``swarm`` command line: run, list, router, agent, monitor; view, show, compare, animate.

Exit codes: 0 done; 1 the run failed (a process died, a wait timed out); 2 bad input
(scenario, flags) with a one-line message and no traceback; 130 interrupted.
"""

import argparse
import os
import signal
import sys
import threading

from agents.view import cli as view_cli
from scenarios import DEFAULT_SCENARIO, ScenarioError, list_shipped, load_scenario

__all__ = ["main"]

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit 2."""

    def error(self, message):
        raise SystemExit(_bad_input(f"{self.prog}: {message}"))


def _bad_input(message):
    print(f"swarm: error: {message}", file=sys.stderr)
    return EXIT_BAD_INPUT


def build_parser():
    """Return the argument parser of ``swarm``."""
    parser = _Parser(prog="swarm", description="Distributed optimal deployment of range-only sensors.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="run a scenario (default: the default swarm scenario)")
    run.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO, help="path or shipped name")
    run.add_argument("--engine", choices=("processes", "reference"), default="processes")
    run.add_argument("--out", help="results folder (default runs/<name>-<timestamp>/)")
    run.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override one scenario key, e.g. control.step=0.05 (repeatable)")
    run.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    run.add_argument("--connect", metavar="ENDPOINT", help="use an existing Zenoh router")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    view_cli.add_run_flags(run)

    sub.add_parser("list", help="list the shipped scenarios")

    router = sub.add_parser("router", help="run a Zenoh router for runs that span machines")
    router.add_argument("--listen", required=True, metavar="ENDPOINT")
    router.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                        help="another router to join (repeatable), e.g. one per host")

    agent = sub.add_parser("agent", help="run one sensor agent")
    agent.add_argument("scenario")
    agent.add_argument("--id", type=int, required=True)
    agent.add_argument("--run-id", required=True)
    agent.add_argument("--connect", required=True, metavar="ENDPOINT")

    monitor = sub.add_parser("monitor", help="run the monitor of a swarm")
    monitor.add_argument("scenario")
    monitor.add_argument("--run-id", required=True)
    monitor.add_argument("--connect", required=True, metavar="ENDPOINT")
    monitor.add_argument("--out")
    monitor.add_argument("--no-plots", action="store_true")
    view_cli.add_commands(sub)
    for command in (run, router, agent, monitor):
        command.add_argument("--zenoh-config", metavar="FILE",
                             help="a Zenoh configuration file (JSON5) to start from: TLS, authentication...")
    return parser


def main(argv=None):
    """Run the ``swarm`` command line and return its exit code."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    previous = _on_sigterm_interrupt()
    try:
        return COMMANDS[args.command](args)
    except ScenarioError as exc:
        return _bad_input(str(exc))
    except KeyboardInterrupt:
        print("swarm: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _on_sigterm_interrupt():
    """Make SIGTERM end a command like Ctrl-C (clean-up, partial results, exit 130).

    Returns the previous handler (None when not in the main thread, where no handler
    can be set).
    """
    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, _sigterm)


def _sigterm(signum, frame):
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # one is enough: the clean-up must not be cut short
    raise KeyboardInterrupt


def _cmd_list(args):
    for name, description in list_shipped():
        print(f"{name:32s} {description}")
    return EXIT_OK


def _check_out(out):
    """Refuse, before the run, a results folder that cannot be made."""
    if out is None:
        return None
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as exc:
        return _bad_input(f"--out {out}: cannot make the results folder ({exc.strerror})")
    return None


def _check_zenoh_config(args):
    """Refuse, before anything starts, a ``--zenoh-config`` file zenoh cannot read (exit 2)."""
    if getattr(args, "zenoh_config", None) is None:
        return None
    from agents.zconfig import check_zenoh_config

    try:
        check_zenoh_config(args.zenoh_config)
    except ValueError as exc:
        return _bad_input(str(exc))
    args.zenoh_config = os.path.abspath(args.zenoh_config)
    return None


def _cmd_run(args):
    scenario = load_scenario(args.scenario, args.overrides)
    bad_out = _check_out(args.out) or _check_zenoh_config(args) or view_cli.check_run_view(args)
    if bad_out is not None:
        return bad_out
    if args.engine == "reference":
        from agents.reference import run_reference

        result = run_reference(scenario)
    else:
        from agents.launcher import run_processes

        try:
            result = run_processes(scenario, connect=args.connect, quiet=args.quiet,
                                   zenoh_config=args.zenoh_config,
                                   view_port=args.view_port if args.view else None)
        except ValueError as exc:  # a flag the processes engine refuses (bad endpoint...)
            return _bad_input(str(exc))
    from agents.results import default_out_dir, print_summary, write_results

    out = args.out or default_out_dir(scenario)
    write_results(result, out, plots=not args.no_plots)
    print_summary(result, out)
    return {"completed": EXIT_OK, "interrupted": EXIT_INTERRUPTED}.get(result.status, EXIT_FAILED)


def _cmd_router(args):
    from agents.router import run_router

    bad = _check_zenoh_config(args)
    if bad is not None:
        return bad
    try:
        return run_router(args.listen, connect=args.connect, zenoh_config=args.zenoh_config)
    except ValueError as exc:  # --listen
        return _bad_input(str(exc))


def _cmd_agent(args):
    from agents.agent import run_agent

    bad = _check_zenoh_config(args)
    if bad is not None:
        return bad
    try:
        return run_agent(load_scenario(args.scenario), args.id, args.run_id, args.connect,
                         zenoh_config=args.zenoh_config)
    except ValueError as exc:  # --id, --run-id or --connect
        return _bad_input(str(exc))


def _cmd_monitor(args):
    from agents.monitor import run_monitor

    bad = _check_zenoh_config(args)
    if bad is not None:
        return bad
    try:
        return run_monitor(load_scenario(args.scenario), args.run_id, args.connect,
                           out=args.out, plots=not args.no_plots, zenoh_config=args.zenoh_config)
    except ValueError as exc:  # --run-id or --connect
        return _bad_input(str(exc))


COMMANDS = {
    "run": _cmd_run,
    "list": _cmd_list,
    "router": _cmd_router,
    "agent": _cmd_agent,
    "monitor": _cmd_monitor,
    **view_cli.COMMANDS,
}

if __name__ == "__main__":
    sys.exit(main())
