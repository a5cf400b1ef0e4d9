"""twin: a digital twin of the GMTA-E1 electric van on a chassis dynamometer.

Importing `twin` loads nothing heavy: the API's names (`twin.run`, `twin.load_vehicle`, ...) are
attributes resolved on first use (PEP 562), so `import twin.units` or the CLI's `--help` does not pay
for numpy's model code, the backward model or MuJoCo.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

#: public name -> the module that defines it
_LAZY = {
    "run": "twin.api",
    "run_backward": "twin.backward",
    "sweep_backward": "twin.backward",
    "load_vehicle": "twin.config",
    "load_cycle": "twin.cycles",
    "run_model": "twin.runs",
    # the studies as DataFrames (twin.api)
    **{name: "twin.api" for name in ("answer", "compare", "grades", "range_test", "steady", "sweep", "topspeed")},
    "range": "twin.api:range_test",  # `twin.range`, as the CLI's `twin range`
}

__all__ = ["__version__", "answer", "compare", "grades", "load_cycle", "load_vehicle", "range", "range_test", "run",
           "run_backward", "run_model", "steady", "sweep", "sweep_backward", "topspeed"]


#: old module paths kept for scripts: `twin.wltc.assigned_cycle(...)` after `import twin`, and
#: `from twin import measured` (the package's code imports the new paths; a structure test checks it)
_MOVED = {
    **{name: f"twin.lab.{name}" for name in ("wltc", "metrics", "coastdown", "dyno_setting", "measured", "synthetic",
                                            "validation", "calibration", "targets", "checks")},
    "battery_solver": "twin.backward.battery_solver",
}


def __getattr__(name: str) -> Any:
    if name in _MOVED:
        value = importlib.import_module(_MOVED[name])
        globals()[name] = value
        return value
    if name in _LAZY:
        module, _, attr = _LAZY[name].partition(":")
        value = getattr(importlib.import_module(module), attr or name)
        globals()[name] = value  # resolved once
        return value
    raise AttributeError(f"module 'twin' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY) | set(_MOVED))
