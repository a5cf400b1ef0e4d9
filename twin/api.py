"""Python API mirroring the CLI, for scripts and notebooks.

    >>> import twin
    >>> p = twin.load_vehicle(overrides=["driveline.final_drive_ratio=3.54"])
    >>> res = twin.run("scenes/dyno.xml", "nedc", p, model="forward")[0]
    >>> res.summary["consumption_wh_per_km"], res.timeseries.head()
"""

from __future__ import annotations

import os
from typing import Any

from twin.config import VehicleParams, load_vehicle
from twin.cycles import Cycle, load_cycle
from twin.errors import TwinInputError
from twin.io import write_run_dir
from twin.results import RunResult
from twin.runs import run_model, truncate_cycle  # noqa: F401 - truncate_cycle: the name scripts know


def write_results(out_dir: str | os.PathLike[str], results: list[RunResult], params: VehicleParams) -> list[Any]:
    """The run folder of `twin run --out` (`twin.io.write_run_dir` with the figures of `twin.plots`)."""
    from twin.plots import run_figures

    return write_run_dir(out_dir, results, params, figures=run_figures())


MODELS = ("forward", "backward", "both")  # twin.runs.MODELS and "both" (backward first)


def run(scene: str | os.PathLike[str] | None, cycle: Cycle | str, params: VehicleParams | None = None,
        model: str = "forward", gear_strategy: str | None = None, progress: bool = False) -> list[RunResult]:
    """Run the forward model, the backward model, or both, on a cycle.

    Each run goes through `twin.runs.run_model`, which ends it where the pack reaches its cut-off
    (`summary["ended_early"]`) and refuses a run whose energy audit is far off.

    Args:
        scene: MJCF scene for the forward model (`scenes/dyno.xml` or `scenes/road.xml`).
        cycle: a Cycle or a cycle name / CSV path.
        params: parameters; None = the default parameter file.
        model: 'forward' (MuJoCo), 'backward' (quasi-static) or 'both' (backward first).
        gear_strategy: None = the parameter file's.
        progress: progress bar for the forward run.

    Returns:
        One RunResult per model run.
    """
    params = params if params is not None else load_vehicle()
    cyc = cycle if isinstance(cycle, Cycle) else load_cycle(cycle)
    if model not in MODELS:
        raise TwinInputError(f"unknown model {model!r} (valid: {', '.join(MODELS)})")
    out = []
    if model in ("backward", "both"):
        out.append(run_model("backward", params, cyc, gear_strategy))
    if model in ("forward", "both"):
        out.append(run_model("forward", params, cyc, gear_strategy, scene, progress=progress))
    return out


def difference(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """b - a for every numeric entry of two summaries (nested dicts too)."""
    out: dict[str, Any] = {}
    for k, va in a.items():
        vb = b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            out[k] = difference(va, vb)
        elif isinstance(va, (int, float)) and isinstance(vb, (int, float)) and not isinstance(va, bool):
            out[k] = vb - va
    return out

