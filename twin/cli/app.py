"""The `twin` argument parser and `main`: every command module adds its sub-command, `main` runs it.

`main` is the one place that turns what can go wrong into one line on stderr and an exit status
(README, "Exit status"):

    0   success
    1   the system refused a write or read (disk full, permission, I/O error)
    2   bad input (a file, a value, an option, an existing output without --force)
    3   the simulation failed (MuJoCo instability, an energy audit far off its limit) or its result is
        refused (a dyno setting that did not converge, a calibration that `--check forward` contradicts)
    4   the run ended early: the pack reached its cut-off before the end of the cycle
    130 interrupted (Ctrl-C, SIGINT)
    141 standard output was closed (`twin cycles | head -1`; closed at start, `>&-`: before any work)
    143 terminated (SIGTERM)

On every exit, temporary outputs that were not renamed into place are removed and output locks are
dropped (`twin.io.release_outputs`).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys

from twin import __version__
from twin.cli import check, compare, cycles, render, run, studies
from twin.cli import calibrate, coastdown, dyno_setting, export, model, validate, view
from twin.cli.common import (  # the exit statuses live with the helpers every command imports
    EXIT_ENDED_EARLY, EXIT_INPUT, EXIT_OK, EXIT_PIPE, EXIT_SIGINT, EXIT_SIGTERM, EXIT_SIMULATION, EXIT_SYSTEM,
    TwinParser)
from twin.cli.flags import translate, with_flags
from twin.errors import ResultRefused, SimulationError, TwinInputError

__all__ = ["EXIT_ENDED_EARLY", "EXIT_INPUT", "EXIT_OK", "EXIT_PIPE", "EXIT_SIGINT", "EXIT_SIGTERM",
           "EXIT_SIMULATION", "EXIT_SYSTEM", "build_parser", "main"]


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is, so that it unwinds like Ctrl-C (temporary files removed)."""


def _on_sigterm(signum: int, frame: object) -> None:  # noqa: ARG001 - signal handler signature
    raise Terminated()


def build_parser() -> argparse.ArgumentParser:
    """The `twin` argument parser."""
    parser = TwinParser(prog="twin", description="Digital twin of the GMTA-E1 electric van on a chassis dynamometer.")
    parser.add_argument("--version", action="version", version=f"twin {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=TwinParser)
    for command in (run, compare, check, cycles):
        command.register(sub)
    studies.register(sub)
    render.register(sub)
    validate.register(sub)
    coastdown.register(sub)
    calibrate.register(sub)
    dyno_setting.register(sub)
    model.register(sub)
    view.register(sub)
    export.register(sub)
    for command_parser in sub.choices.values():  # every command's errors name its flags (twin.cli.flags)
        func = command_parser.get_default("func")
        if func is not None:
            command_parser.set_defaults(func=with_flags(func))
    return parser


def _quiet_stdout() -> None:
    """Point stdout at /dev/null, so that flushing it again at exit raises nothing."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


def _stdout_closed() -> bool:
    """Standard output was closed before the program started (`twin cycles >&-`): Python then sets
    sys.stdout to None. An in-memory stream (tests, an embedding program) has no descriptor and is open."""
    if sys.stdout is None:
        return True
    try:
        fd = sys.stdout.fileno()
    except (OSError, ValueError, AttributeError):
        return False
    try:
        os.fstat(fd)
    except OSError:
        return True
    return False


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status (see the module docstring)."""
    from twin.io import release_outputs

    if _stdout_closed():  # as a closed pipe, before any work: nothing is computed or written
        print("twin: standard output is closed", file=sys.stderr)
        return EXIT_PIPE

    previous = None
    try:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread (main called from a thread): leave SIGTERM alone
        pass
    parser = build_parser()
    from twin import io as twin_io

    twin_io.COMMAND_LINE = ["twin", *(sys.argv[1:] if argv is None else argv)]  # summary.json's provenance
    try:
        args = parser.parse_args(argv)
        if not getattr(args, "func", None):
            parser.print_help()
            return EXIT_INPUT
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, inside the handlers below, not at interpreter exit
        return code
    except TwinInputError as exc:
        print(f"twin: error: {translate(exc)}", file=sys.stderr)
        return EXIT_INPUT
    except SimulationError as exc:
        what = "result refused" if isinstance(exc, ResultRefused) else "simulation failed"
        print(f"twin: {what}: {exc}", file=sys.stderr)
        return EXIT_SIMULATION
    except Terminated:
        print("twin: terminated", file=sys.stderr)
        return EXIT_SIGTERM
    except KeyboardInterrupt:
        print("twin: interrupted", file=sys.stderr)
        return EXIT_SIGINT
    except BrokenPipeError:
        _quiet_stdout()
        print("twin: output closed before everything was written", file=sys.stderr)
        return EXIT_PIPE
    except OSError as exc:  # disk full, permission denied, I/O error while writing or reading
        where = f": '{exc.filename}'" if getattr(exc, "filename", None) else ""
        print(f"twin: error: {exc.strerror or type(exc).__name__}{where}", file=sys.stderr)
        return EXIT_SYSTEM
    finally:
        twin_io.COMMAND_LINE = None  # a later write from Python (same process) records no command
        release_outputs()
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
