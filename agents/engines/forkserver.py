"""The agents' fork server: ``python -m agents.engines.forkserver [SCENARIO]``.

A fresh interpreter, started by the launcher with ``subprocess`` (never a fork of a
process that opened Zenoh), that imports the agent's code once, loads the run's scenario
once, and then forks one child per request: each child is an agent with nothing left to
import or parse. It never opens a Zenoh session itself (a process whose session threads
run must not fork), and it checks that it still has one thread before each fork.

Protocol, one line each way (the launcher's side is :mod:`agents.engines.forked`):

- stdin, one JSON object per line: ``{"name": "agent 3", "log": PATH, "scenario": PATH,
  "id": 3, "run_id": R, "connect": ENDPOINT, "zenoh_config": PATH or null, "fresh": BOOL}``
  (``fresh``: the first process of that id in the run, see :func:`agents.agent.process.run_agent`);
- stdout: ``ready`` once the imports are done; ``pid PID NAME`` once a child is forked;
  ``exit CODE NAME`` once it is reaped (``CODE`` negative: killed by that signal);
  ``closed`` when stdin has ended and every request read has been forked. The server
  exits once stdin has ended and every child has been reaped.

A child makes its own session (``setsid``: its own process group, as the launcher's other
children), names itself ``agent I`` (``/proc/PID/comm``, what ``ps`` and ``top`` show; its
command line stays the server's), points stdin and stdout at /dev/null and stderr at its
log, and runs :func:`agents.agent.process.run_agent` in the frame of ``swarm agent``
(:func:`agents.command.run_command`: SIGTERM as Ctrl-C, exit codes 0, 1, 2, 3, 4, 130).

Forked children share the server's memory pages (copy on write; :func:`gc.freeze` keeps
the collector from touching the imported objects, and so from copying them) and its
memory layout, which makes the rounds cheaper on a few cores (benchmarks/README.md,
"One memory layout"). ``OPENBLAS_NUM_THREADS=1`` is set before numpy is imported: no BLAS
thread pool, so the server stays single-threaded.
"""

import ctypes
import gc
import json
import os
import select
import signal
import sys

from agents import timeline

__all__ = ["main"]

_PR_SET_NAME = 15


def _preload(scenario_path):
    """Import what an agent runs; return ``{path: (scenario, prepared)}`` with the run's scenario loaded.

    ``prepared``: the keywords of :func:`agents.agent.process.run_agent` that every agent of
    the run would compute alike (its plan, the scenario's fingerprint).
    """
    import numpy  # noqa: F401
    import numpy.random  # noqa: F401  (numpy imports it on first use: 8-16 ms in every child otherwise)
    import zenoh  # noqa: F401  (the module only: no session, no runtime thread)

    import agents.agent.process  # noqa: F401
    import agents.agent.roles  # noqa: F401  (every sensor loop and link)
    import agents.command  # noqa: F401  (the frame every child runs in)
    from agents.fingerprint import fingerprint
    from agents.plan import plan_run
    from scenarios import load_scenario

    if not scenario_path:
        return {}
    scenario = load_scenario(scenario_path)
    try:  # what every agent of the run computes alike: once here (2-4 ms an agent at n = 500)
        prepared = {"plan": plan_run(scenario), "scenario_fingerprint": fingerprint(scenario.resolved)}
    except Exception:  # noqa: BLE001 - each agent then finds (and reports) the problem itself
        prepared = {}
    return {scenario_path: (scenario, prepared)}


def _threads():
    try:
        return len(os.listdir("/proc/self/task"))
    except OSError:
        return 1


def _set_name(name):
    """Set this process's name (``/proc/self/comm``, 15 bytes at most), if the C library allows."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_NAME, name.encode()[:15], 0, 0, 0)
    except (OSError, AttributeError):
        pass


def _redirect(log_path):
    null = os.open(os.devnull, os.O_RDWR)
    log = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(null, 0)
    os.dup2(null, 1)
    os.dup2(log, 2)
    os.close(null)
    os.close(log)


def _child(request, scenarios, wake_fds):
    """The forked agent: never returns (``os._exit`` with the agent's exit code)."""
    code = 1
    try:
        timeline.forget()
        timeline.mark("fork")
        os.setsid()
        signal.set_wakeup_fd(-1)
        for fd in wake_fds:
            os.close(fd)
        for sig in (signal.SIGCHLD, signal.SIGTERM):
            signal.signal(sig, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        _redirect(request["log"])
        _set_name(f"agent {request['id']}")
        gc.enable()
        from agents.agent.process import run_agent
        from agents.command import bad_input, run_command
        from scenarios import load_scenario

        def agent(_):
            path = request["scenario"]
            scenario, prepared = scenarios[path] if path in scenarios else (load_scenario(path), {})
            try:
                return run_agent(scenario, int(request["id"]), request["run_id"], request["connect"],
                                 zenoh_config=request.get("zenoh_config"), fresh=bool(request.get("fresh")),
                                 **prepared)
            except ValueError as exc:  # --id, --run-id, --connect, --zenoh-config: as `swarm agent`
                return bad_input(str(exc))

        code = run_command(agent, None)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    except BaseException:  # noqa: BLE001 - the agent's last words go to its log
        import traceback

        traceback.print_exc()
    finally:
        try:
            sys.stderr.flush()
        finally:
            os._exit(code if isinstance(code, int) and 0 <= code < 256 else 1)


def _say(line):
    try:
        os.write(1, (line + "\n").encode())
    except BrokenPipeError:  # the launcher is gone (kill -9): keep reaping the children anyway
        pass


def _reap(names):
    """Report every child that has ended (``exit CODE NAME``)."""
    while names:
        try:
            pid, status = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            return
        _say(f"exit {os.waitstatus_to_exitcode(status)} {names.pop(pid, '?')}")


def serve(scenarios):
    """Fork a child per request read on stdin until stdin ends and every child is reaped."""
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_r, False)
    os.set_blocking(wake_w, False)
    signal.set_wakeup_fd(wake_w)  # SIGCHLD wakes the select below
    signal.signal(signal.SIGCHLD, lambda *_: None)
    names, pending, reading = {}, b"", True
    stdin = sys.stdin.fileno()
    _say("ready")
    while reading or names:
        ready = select.select([stdin, wake_r] if reading else [wake_r], [], [], 1.0)[0]
        if wake_r in ready:
            while True:
                try:
                    if not os.read(wake_r, 4096):
                        break
                except BlockingIOError:
                    break
        if stdin in ready:
            chunk = os.read(stdin, 1 << 16)
            reading = bool(chunk)
            *lines, pending = (pending + chunk).split(b"\n")
            for line in lines:
                if line.strip():
                    _fork(json.loads(line), scenarios, names, (wake_r, wake_w))
            if not reading:
                _say("closed")
                timeline.mark("closed")
                timeline.write("fork server")
        _reap(names)


def _fork(request, scenarios, names, wake_fds):
    if _threads() != 1:  # a fork would copy a lock some other thread holds
        raise RuntimeError(f"the fork server has {_threads()} threads; it forks only with one")
    pid = os.fork()
    if pid == 0:
        _child(request, scenarios, wake_fds)
    names[pid] = request["name"]
    _say(f"pid {pid} {request['name']}")
    timeline.mark("forked")


def main(argv=None):
    """Run the fork server (``argv``: the scenario to load once, optional)."""
    argv = sys.argv[1:] if argv is None else argv
    os.environ["OPENBLAS_NUM_THREADS"] = "1"  # before numpy: no BLAS threads in a process that forks
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the launcher's to handle
    scenarios = _preload(argv[0] if argv else None)
    gc.collect()
    gc.freeze()  # the children share these objects: no collection walks (and copies) them
    timeline.mark("ready")
    serve(scenarios)
    return 0


if __name__ == "__main__":
    sys.exit(main())
