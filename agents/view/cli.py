"""The ``swarm`` subcommands of this package: view, show, compare, animate; and ``run --view``.

:func:`add_commands` declares them on the ``swarm`` parser; :data:`COMMANDS` maps each
to its handler, which returns the exit code (2 with one line on stderr for bad input:
a RUN_DIR that is not a results folder, a flag out of range).
"""

import sys

from agents.command import bad_input as _bad

__all__ = ["COMMANDS", "add_commands", "add_run_flags", "check_run_view"]


def add_run_flags(run):
    """Add ``--view`` and ``--view-port`` to the ``swarm run`` parser."""
    run.add_argument("--view", action="store_true",
                     help="serve a live page of the run on 127.0.0.1 (needs the extra 'view')")
    run.add_argument("--view-port", type=int, default=0, metavar="PORT",
                     help="the live page's port (default: a free one, printed)")


def check_run_view(args):
    """Return None if ``swarm run``'s ``--view`` flags can be honoured, else the exit code 2."""
    if not args.view:
        return _bad("--view-port: only with --view") if args.view_port else None
    from agents.view import ViewUnavailable, require_web

    if args.engine != "processes":
        return _bad("--view: the live view watches the processes engine (drop --engine reference)")
    if not 0 <= args.view_port <= 65535:
        return _bad(f"--view-port {args.view_port}: expected a port in 0..65535 (0: a free one)")
    try:
        require_web()
    except ViewUnavailable as exc:
        return _bad(f"--view: {exc}")
    return None


def add_commands(sub):
    """Declare ``view``, ``show``, ``compare`` and ``animate`` on the subparsers ``sub``."""
    from scenarios import DEFAULT_SCENARIO

    view = sub.add_parser("view", help="serve a live page of a run that is going (or about to)")
    view.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO,
                      help="the run's scenario, path or shipped name (default: the default swarm scenario)")
    view.add_argument("--connect", required=True, metavar="ENDPOINT", help="the run's router")
    view.add_argument("--run-id", required=True)
    view.add_argument("--view-port", type=int, default=0, metavar="PORT")
    view.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    view.add_argument("--zenoh-config", metavar="FILE")

    show = sub.add_parser("show", help="print a results folder's summary (as swarm run does)")
    show.add_argument("run_dir", metavar="RUN_DIR")
    show.add_argument("--json", action="store_true", help="the raw summary.json")

    compare = sub.add_parser("compare", help="compare results folders: one figure, one table")
    compare.add_argument("run_dirs", nargs="+", metavar="RUN_DIR")
    compare.add_argument("--out", default=".", metavar="DIR",
                         help="where compare.csv and compare.png go (default: the current folder)")
    compare.add_argument("--no-plots", action="store_true", help="no compare.png")

    animate = sub.add_parser("animate", help="a results folder's trajectory as a GIF or MP4")
    animate.add_argument("run_dir", metavar="RUN_DIR")
    animate.add_argument("--out", metavar="FILE", help="FILE.gif or FILE.mp4 (default RUN_DIR/trajectory.gif)")
    animate.add_argument("--fps", type=float, default=None, help="frames per second (default 20)")
    animate.add_argument("--frames", type=int, default=None, metavar="N",
                         help="at most N frames, evenly spaced over the run (default 240)")


def _cmd_view(args):
    from agents.view import ViewUnavailable
    from agents.view.live import run_view
    from agents.transport.zconfig import check_zenoh_config
    from scenarios import load_scenario

    if not 0 <= args.view_port <= 65535:
        return _bad(f"--view-port {args.view_port}: expected a port in 0..65535 (0: a free one)")
    scenario = load_scenario(args.scenario, args.overrides)
    try:
        if args.zenoh_config is not None:
            check_zenoh_config(args.zenoh_config)
        return run_view(scenario, args.run_id, args.connect, port=args.view_port,
                        zenoh_config=args.zenoh_config)
    except (ViewUnavailable, ValueError) as exc:  # the extra, --run-id, --connect, --view-port
        return _bad(str(exc))


def _cmd_show(args):
    from agents.view.folder import BadRunDir
    from agents.view.show import show

    try:
        return show(args.run_dir, as_json=args.json)
    except BadRunDir as exc:
        return _bad(str(exc))


def _cmd_compare(args):
    from agents.view.compare import compare
    from agents.view.folder import BadRunDir

    try:
        compare(args.run_dirs, out=args.out, plots=not args.no_plots)
    except BadRunDir as exc:
        return _bad(str(exc))
    except OSError as exc:
        return _bad(f"--out {args.out}: cannot write there ({exc.strerror})")
    return 0


def _cmd_animate(args):
    from agents.view.animate import DEFAULT_FPS, MAX_FRAMES, NothingToDraw, animate
    from agents.view.folder import BadRunDir, load_run

    fps = DEFAULT_FPS if args.fps is None else args.fps
    frames = MAX_FRAMES if args.frames is None else args.frames
    if frames < 1:
        return _bad(f"--frames {frames}: expected at least 1")
    try:
        run = load_run(args.run_dir)
        if run.status != "completed" and run.summary.get("final") is not None and run.summary.get("steps", 0):
            print(f"swarm animate: the run's status is {run.status} ({run.summary.get('reason') or 'no reason'});"
                  f" animating the {run.summary.get('steps', 0)} step(s) it recorded", file=sys.stderr)
        path, count = animate(args.run_dir, args.out, fps=fps, max_frames=frames, progress=sys.stderr)
    except BadRunDir as exc:
        return _bad(str(exc))
    except NothingToDraw as exc:
        print(f"swarm animate: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {path} ({count} frames at {fps:g} fps)")
    return 0


COMMANDS = {"view": _cmd_view, "show": _cmd_show, "compare": _cmd_compare, "animate": _cmd_animate}
