"""Python API mirroring the CLI, for scripts and notebooks.

    >>> import twin
    >>> p = twin.load_vehicle(overrides=["driveline.final_drive_ratio=3.54"])
    >>> res = twin.run("scenes/dyno.xml", "nedc", p, model="forward")[0]
    >>> res.summary["consumption_wh_per_km"], res.timeseries.head()   # consumption at the pack terminals

The studies return pandas DataFrames, one row per point, with the study's own result (optima,
statistics, savings) in ``DataFrame.attrs["result"]``:

    >>> twin.sweep(["nedc", "wltc2"], "3.0:5.0:0.05")          # Fig. 7
    >>> twin.grades("wltc3b", [4.3, 3.54], n_profiles=10)      # Fig. 12, one row per run
    >>> twin.steady([60, 90], [4.3, 3.54]); twin.topspeed([4.3, 3.54]); twin.range("wltc3b", [4.3])
    >>> twin.compare("nedc")                                   # forward vs backward, causes
    >>> twin.answer(models=["backward"])                       # the study's question, one row per cycle
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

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



# ----------------------------------------------------------------------------------------------- studies
# Each study as a DataFrame (pandas imported on first use); the study's whole result dict is in
# `df.attrs["result"]` (optima, statistics, savings), so a script needs nothing of the CLI.


def _frame(rows: list[dict[str, Any]], result: dict[str, Any]):  # noqa: ANN202 - pandas.DataFrame
    import pandas as pd

    df = pd.DataFrame(rows)
    df.attrs["result"] = result
    return df


def _cycle(c: Cycle | str) -> Cycle:
    return c if isinstance(c, Cycle) else load_cycle(c)


def _ratios(final_ratios: Any, params: VehicleParams | None = None) -> list[float]:
    """A list or 'START:STOP:STEP'; None: the study's two axles (`final_ratios` of `params`' study figures)."""
    if final_ratios is None:
        from twin.config import load_study_figures

        return [float(x) for x in load_study_figures(params).final_ratios]
    if isinstance(final_ratios, str):
        from twin.studies import parse_ratios

        return parse_ratios(final_ratios)
    return [float(x) for x in np.atleast_1d(final_ratios)]


def sweep(cycles: Any = ("nedc", "wltc2", "wltc3b"), final_ratios: Any = "3.0:5.0:0.05",
          params: VehicleParams | None = None, model: str = "backward", **kw: Any):  # noqa: ANN201
    """Consumption against the final ratio (Fig. 7): one row per (cycle, ratio), as `twin sweep`.

    `cycles`: names, Cycles or a comma list; `final_ratios`: a list or 'START:STOP:STEP'; `kw` go to
    `twin.studies.sweep.run_sweep` (gear_strategy, scene, executor). attrs["result"]["cycles"][name] holds
    each cycle's optimum.
    """
    from twin.studies import sweep as study

    names = cycles.split(",") if isinstance(cycles, str) else list(cycles)
    res = study.run_sweep(params or load_vehicle(), [_cycle(c) for c in names], _ratios(final_ratios), model=model,
                          **kw)
    return _frame(study.csv_rows(res), res)


def grades(cycle: Cycle | str = "wltc3b", final_ratios: Any = None, n_profiles: int | None = None,
           seed: int | None = None, generator: str = "paper", params: VehicleParams | None = None,
           model: str = "backward", **kw: Any):  # noqa: ANN201
    """The random road-grade study (Fig. 12): one row per (profile, ratio); attrs["result"] has the
    statistics per ratio and the savings against the first ratio (`twin.studies.grades.run_grades`).
    None: the study's axles, its number of profiles, the CLI's seed."""
    from twin.studies import grades as study

    p = params or load_vehicle()
    res = study.run_grades(p, _cycle(cycle), _ratios(final_ratios, p), n_profiles,
                           study.SEED if seed is None else seed, generator, model=model, **kw)
    return _frame(res["runs"], res)


def steady(speeds_kmh: Any = None, final_ratios: Any = None, params: VehicleParams | None = None,
           model: str = "backward", **kw: Any):  # noqa: ANN201
    """One minute at constant speed in every gear (Fig. 13, 15): one row per (ratio, speed, gear).
    None: the study's speeds (`gears_by_speed_kph` of the study figures) and axles."""
    from twin.config import load_study_figures
    from twin.studies import steady as study

    p = params or load_vehicle()
    speeds = tuple(load_study_figures(p).gears_by_speed_kph) if speeds_kmh is None else np.atleast_1d(speeds_kmh)
    res = study.run_steady(p, [float(v) for v in speeds], _ratios(final_ratios, p), model=model, **kw)
    return _frame(res["points"], res)


def topspeed(final_ratios: Any = None, params: VehicleParams | None = None, model: str = "backward",
             **kw: Any):  # noqa: ANN201
    """Top speed per gear, road load and dyno unloaded (Fig. 8): one row per (ratio, gear);
    attrs["result"]["max"] has the best gear per ratio. None: the study's axles."""
    from twin.studies import topspeed as study

    p = params or load_vehicle()
    res = study.run_topspeed(p, _ratios(final_ratios, p), model=model, **kw)
    return _frame(res["gears"], res)


def range_test(cycle: Cycle | str = "wltc3b", final_ratios: Any = None, params: VehicleParams | None = None,
               model: str = "backward", **kw: Any):  # noqa: ANN201
    """Range from full charge repeating a cycle (`twin range`): one row per ratio (its repetitions are in
    attrs["result"]["results"][k]["repetitions"]). Also importable as `twin.range`. None: the parameter
    file's own final ratio."""
    from twin.studies import range_test as study

    p = params or load_vehicle()
    frs = [p.driveline.final_drive_ratio] if final_ratios is None else _ratios(final_ratios, p)
    res = study.run_ranges(p, _cycle(cycle), frs, model=model, **kw)
    return _frame([{k: v for k, v in r.items() if k != "repetitions"} for r in res["results"]], res)


def compare(cycle: Cycle | str = "nedc", params: VehicleParams | None = None, scene: str = "dyno",
            **kw: Any):  # noqa: ANN201
    """Forward against backward on one cycle (`twin compare`): one row per cause of the difference;
    attrs["result"] has both summaries and the chain of energies (its aligned series left out)."""
    from twin.studies import compare as study

    res = study.run_compare(params or load_vehicle(), _cycle(cycle), scene, **kw)
    return _frame(res["attribution"], {k: v for k, v in res.items() if k != "series"})


def answer(params: VehicleParams | None = None, models: Any = ("backward", "forward"), **kw: Any):  # noqa: ANN201
    """The study's question (`twin answer`): one row per cycle, the saving of 3.54 over 4.3 at the pack
    terminals per model (columns `<model>_saving_wh`, `<model>_saving_pct`, ...) beside the study's."""
    from twin.studies import answer as study

    res = study.run_answer(params or load_vehicle(), models=list(models), **kw)
    rows = []
    for r in res["rows"]:
        row: dict[str, Any] = {"cycle": r["cycle"], "study_saving_wh": (r["study"] or {}).get("saving_wh"),
                               "study_saving_pct": (r["study"] or {}).get("saving_pct")}
        for m in res["models"]:
            row.update({f"{m}_{k}": v for k, v in r[m].items() if not isinstance(v, dict)})
        rows.append(row)
    return _frame(rows, res)
