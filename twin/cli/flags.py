"""The one table from library parameter names to command-line flags.

The library names the parameter that brought a bad value (`twin.errors.param`); on the command line the
error shows the flag instead. `translate` renders an error with the flags; `with_flags` wraps a command
handler so that whatever it raises reads in flags (`twin.cli.app.build_parser` wraps every command).
A parameter without an entry is shown by its name. `tests/unit/test_structure_imports.py` checks that
every parameter a library `raise` names has an entry here.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

from twin.errors import TwinInputError

#: library parameter -> command-line flag
FLAGS: dict[str, str] = {
    # parameters and models (twin.config, twin.resources, twin.runs)
    "overrides": "--set",
    "params_path": "--params PATH",
    "model": "--model",
    "scene": "--scene",
    "cycle": "--cycle",
    # outputs (twin.io)
    "force": "--force",
    "out": "--out",
    # executors (twin.executor)
    "max_workers": "--workers",
    "workers": "--workers",
    "dask_address": "--dask",
    "address": "--dask",
    "timeout_s": "--dask-timeout",
    # studies (twin.studies)
    "final_ratios": "--fr",
    "speeds_kmh": "--speeds",
    "max_repetitions": "--max-repetitions",
    "n_profiles": "--profiles",
    "rms_grade": "--rms-grade-pct",
    "corr_length_m": "--corr-length-m",
    "net_climb_m": "--net-climb-m",
    "generator": "--generator",
    "maps": "--maps",
    # the GTR 15 adaptation (twin.lab.wltc)
    "downscale": "--downscale",
    "cap": "--cap",
    # calibration and the dyno setting (twin.lab)
    "keys": "--fit",
    "bounds": "--bounds",
    "measured_set": "--measured-set",
    # video (twin.render)
    "video_path": "--video",
    "camera": "--camera",
    "size": "--size",
    "fps": "--fps",
    "speedup": "--speedup",
    "start_s": "--start",
    "end_s": "--end",
    "quality": "--quality",
    "spin": "--spin",
    # the browser view and the PyBaMM export (twin.view, twin.export)
    "port": "--port",
    "host": "--host",
    "dt_s": "--dt",
}


def flag_of(name: str) -> str:
    """The flag of a library parameter (its name where the CLI has no flag for it)."""
    return FLAGS.get(name, name)


def translate(exc: TwinInputError) -> TwinInputError:
    """The same error, its parameters written as flags (the error itself where it names none)."""
    if not exc.parameters:
        return exc
    out = type(exc)(exc.text(flag_of))
    out.__cause__, out.__suppress_context__ = exc.__cause__, True
    return out


F = TypeVar("F", bound=Callable[..., Any])


def with_flags(func: F) -> F:
    """`func` with its TwinInputErrors written in flags (see `translate`)."""
    if getattr(func, "__wrapped_with_flags__", False):
        return func

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except TwinInputError as exc:
            new = translate(exc)
            if new is exc:
                raise
            raise new from None

    wrapper.__wrapped_with_flags__ = True  # type: ignore[attr-defined]
    return wrapper  # type: ignore[return-value]
