"""Helpers shared by the `twin` commands: the parser class, the vehicle-parameter options, number
parsers and the input/output checks that run before any work is done.

Nothing here imports the heavy parts of the library at module level, so building the parser stays fast.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from twin.errors import TwinInputError, first_line  # noqa: F401 - first_line: the CLI modules import it from here

# exit statuses of `twin` (documented in twin.cli.app and README, "Exit status")
EXIT_OK, EXIT_SYSTEM, EXIT_INPUT, EXIT_SIMULATION, EXIT_ENDED_EARLY = 0, 1, 2, 3, 4
EXIT_SIGINT, EXIT_PIPE, EXIT_SIGTERM = 130, 141, 143


HELP_WIDTH = 100
"""The widest line a command's --help examples may have (so that they copy and paste unwrapped)."""


def examples(*commands: str, note: str | None = None) -> str:
    """A command's --help epilog: its examples one per line as typed (a long one continued with a backslash
    and a newline), under "example:" or "examples:" (`note` in brackets before the colon). The formatter prints
    them as they are; tests/integration/test_examples.py runs each one and checks the width."""
    head = ("example" if len(commands) == 1 else "examples") + (f" ({note})" if note else "") + ":"
    return head + "\n" + "\n".join("  " + c.replace("\\\n", "\\\n      ") for c in commands)


class ExamplesFormatter(argparse.HelpFormatter):
    """argparse's formatter, except that an epilog made by `examples` is printed as written."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        if text.startswith(("example:", "examples:", "example (", "examples (")):
            return "".join(indent + line for line in text.splitlines(keepends=True))
        return super()._fill_text(text, width, indent)


class TwinParser(argparse.ArgumentParser):
    """argparse with one-line errors: a bad option raises TwinInputError (printed by `main`, exit 2)."""

    def __init__(self, *args, **kwargs) -> None:  # noqa: ANN002, ANN003
        kwargs.setdefault("formatter_class", ExamplesFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:  # noqa: D102
        raise TwinInputError(f"{self.prog}: {message}")


# ----------------------------------------------------------------------------------------------- argument types


def number(flag: str) -> Callable[[str], float]:
    """argparse type: any float (the message names `flag`)."""
    def parse(text: str) -> float:
        try:
            return float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} expects a number, got {text!r}") from None
    return parse


def finite_number(flag: str, positive: bool = False) -> Callable[[str], float]:
    """argparse type: a finite float, optionally > 0."""
    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} expects a number, got {text!r}") from None
        if x != x or x in (float("inf"), float("-inf")):
            raise argparse.ArgumentTypeError(f"{flag} expects a finite number, got {text!r}")
        if positive and not x > 0:
            raise argparse.ArgumentTypeError(f"{flag} must be > 0, got {text!r}")
        return x
    return parse


def int_at_least(lo: int, flag: str, hi: int | None = None) -> Callable[[str], int]:
    """argparse type: a whole number >= lo (and <= hi, a documented size limit, when given)."""
    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} expects a whole number, got {text!r}") from None
        if n < lo:
            raise argparse.ArgumentTypeError(f"{flag} must be at least {lo}, got {n}")
        if hi is not None and n > hi:
            raise argparse.ArgumentTypeError(f"{flag} must be at most {hi} (the limit), got {n}")
        return n
    return parse


# ----------------------------------------------------------------------------------------------- parameters


def add_vehicle_options(p: argparse.ArgumentParser) -> None:
    """Add --params, --set and --fr (one final ratio) to a command."""
    g = p.add_argument_group("vehicle parameters")
    g.add_argument("--params", metavar="YAML", help="parameter file (default: models/van/params.yaml next to the "
                   "scene's folder, else the shipped one)")
    g.add_argument("--set", dest="overrides", metavar="KEY=VALUE", action="append", default=[],
                   help="override one parameter by its dotted key, e.g. --set vehicle.mass_kg=1500 (repeatable)")
    g.add_argument("--fr", "--final-ratio", dest="fr", metavar="RATIO", type=number("--fr"),
                   help="final-drive ratio (shorthand for --set driveline.final_drive_ratio=RATIO)")


def load_params_for(args: argparse.Namespace, scene: str | None = None):  # noqa: ANN201 - VehicleParams
    """Parameters from --params (or the default next to the scene), with --set and --fr applied."""
    from twin.config import load_vehicle

    path = args.params
    if path is None and scene is not None:
        cand = Path(scene).resolve().parent.parent / "models" / "van" / "params.yaml"
        if cand.is_file():
            path = cand
    overrides = list(args.overrides)
    if args.fr is not None:
        overrides.append(f"driveline.final_drive_ratio={args.fr!r}")
    return load_vehicle(path, overrides)


# ----------------------------------------------------------------------------------------------- checks and output


def check_scene(scene: str | None, params: Any = None) -> Path:
    """A scene by name ('dyno', 'road') or path, or TwinInputError when it is neither; with `params`, also
    build its physics model, so that a scene the forward model cannot use is refused before any work."""
    from twin.resources import scene_path

    path = scene_path("dyno" if scene is None else scene)
    if params is not None:
        from twin.forward.sim import build_model

        build_model(path, params, physics_only=True)
    return path


def check_outputs(out: str | None, known: Sequence[str], force: bool, flag: str = "--out"):  # noqa: ANN201
    """Claim an output folder before any work (`twin.io.claim_output`); None without --out.

    `known` names the files the command writes: an existing folder is replaced (with --force) only
    when it holds some of them, i.e. when it is an earlier result of the same kind.
    """
    if out is None:
        return None
    from twin.io import claim_output

    return claim_output(out, flag=flag, folder=True, force=force, known=known)


def emit(args: argparse.Namespace, result: Any, text: str, target: Any,
         writer: Callable[[Path], Any]) -> int:
    """Print `result` as JSON (--json) or `text`; with an output target, fill it by `writer(folder)`
    and rename it into place."""
    from twin.io import to_json

    print(to_json(result) if args.json else text)
    if target is not None:
        writer(target.tmp)
        target.commit()
        if not args.json:
            print(f"results written to {target.path}/")
    return 0


def write_file_output(args: argparse.Namespace, target: Any, text: str, what: str) -> None:
    """Write `text` to a claimed one-file output (`claim_output(folder=False)`; None: no --out) and
    put it in place; say so unless --json."""
    if target is None:
        return
    from twin.io import write_text

    write_text(target.path, text)
    target.commit()
    if not args.json:
        print(f"{what} written to {target.path}")

