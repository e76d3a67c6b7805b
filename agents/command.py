"""The frame every ``swarm`` command runs in: exit codes, one-line errors, SIGTERM as Ctrl-C.

Exit codes: 0 done; 1 the run failed (a process died, a wait timed out); 2 bad input
(scenario, flags) with one line per error (``swarm: error: <key>: <message>``) and no
traceback; 130 interrupted.
"""

import argparse
import os
import signal
import sys
import threading

from scenarios import ScenarioError

__all__ = ["EXIT_BAD_INPUT", "EXIT_FAILED", "EXIT_INTERRUPTED", "EXIT_OK", "Parser", "bad_input", "run_command"]

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit 2.

    The line is ``swarm: error: <message>`` for the top-level parser and
    ``swarm: error: <command>: <message>`` for a subcommand's (``swarm`` said once).
    """

    def error(self, message):
        command = self.prog.split(" ", 1)[1] if " " in self.prog else ""
        raise SystemExit(bad_input(f"{command}: {message}" if command else message))


def bad_input(message):
    """Print ``swarm: error: <line>`` on stderr for each line of ``message``; return exit code 2."""
    for line in str(message).splitlines() or [""]:
        print(f"swarm: error: {line}", file=sys.stderr)
    return EXIT_BAD_INPUT


def run_command(command, args):
    """Run ``command(args)`` in the frame; return its exit code.

    A :class:`~scenarios.ScenarioError` is bad input (exit 2, one line per error); Ctrl-C, and
    SIGTERM while the command runs, end it as an interrupt (exit 130) after its own
    clean-up has run; a reader of stdout that went away (``swarm list | head``) ends it
    quietly with exit 0.
    """
    previous = _on_sigterm_interrupt()
    try:
        code = command(args)
        sys.stdout.flush()  # here, not at exit: a closed pipe is then handled below
        return code
    except BrokenPipeError:
        return _reader_gone()
    except ScenarioError as exc:
        return bad_input(str(exc))
    except KeyboardInterrupt:
        print("swarm: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _reader_gone():
    """The reader of stdout went away (``swarm list | head``): not an error, exit 0.

    stdout is pointed at /dev/null so that the interpreter's last flush is silent.
    """
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)
    return EXIT_OK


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
