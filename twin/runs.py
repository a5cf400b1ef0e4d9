"""Run a model by name: the one dispatcher that the API, the studies, validation and targets use.

:func:`run_model` runs the backward (quasi-static, `twin.backward`) or the forward (MuJoCo,
`twin.forward`, imported on first use) model on one cycle and applies the one end-of-pack rule:

- ``pack_end="stop"`` (the default): where `twin.results.pack_end` finds the pack stopping the van
  (under-voltage cut-off, over-current, power limit, SOC minimum) the model is run again on the cycle
  up to that moment, so that every figure of the summary is the run the van really drove;
  ``summary["ended_early"]`` records the reason, the time and the distance (None for a whole cycle).
  The energy audit must then close within `twin.results.AUDIT_ERROR_PCT`.
- ``pack_end="keep"``: the whole cycle is run and the caller reads the pack's flags itself (the range
  study, which carries the state of charge from one repetition to the next); the audit is required
  where the pack never stops the van (past the cut-off the caller cuts the run).
"""

from __future__ import annotations

import dataclasses
import importlib
import os
from typing import Any

import numpy as np

from twin.config import VehicleParams
from twin.cycles import Cycle
from twin.errors import TwinInputError
from twin.units import KPH_TO_MPS, RAD_S_TO_RPM
from twin.results import RunResult, pack_end as find_pack_end, require_audit

MODELS = ("backward", "forward")
"""The models `run_model` runs ('both' is the API's and the CLI's shorthand for the two in this order)."""
DEFAULT_SCENE = "dyno"  # a shipped scene by name (twin.resources)
PACK_END_RULES = ("stop", "keep")
STEADY_DURATION_S = 60.0  # length of a constant-speed run (twin.studies.steady, twin.lab.targets)
_START_TOL_S = 1e-9


def forward_module() -> Any:
    """`twin.forward`, imported on first use; TwinInputError when it does not exist (yet)."""
    try:
        mod = importlib.import_module("twin.forward")
    except ModuleNotFoundError as exc:
        if exc.name in ("twin.forward", "twin"):
            raise TwinInputError("model: the forward model is not available (no module twin.forward); "
                                 "use the backward model") from None
        raise TwinInputError(f"model: the forward model is not available: {exc}") from None
    if not hasattr(mod, "run_forward"):
        raise TwinInputError("model: the forward model is not available (twin.forward has no run_forward)")
    return mod


def check_model(model: str) -> None:
    """Validate a model name and, for 'forward', that the forward model can be imported.

    Raises:
        TwinInputError: unknown name or missing forward model.
    """
    if model not in MODELS:
        raise TwinInputError(f"unknown model {model!r} (valid: {', '.join(MODELS)})")
    if model == "forward":
        forward_module()


def truncate_cycle(cycle: Cycle, end_s: float) -> Cycle:
    """The cycle up to `end_s` (an interpolated last sample where `end_s` falls between samples)."""
    t = np.asarray(cycle.time_s)
    keep = t < end_s - _START_TOL_S
    tt = np.append(t[keep], end_s)
    phase = tuple(np.asarray(cycle.phase, dtype=object)[np.clip(np.searchsorted(t, tt, side="right") - 1, 0,
                                                                       t.size - 1)]) if any(cycle.phase) else ()
    return dataclasses.replace(cycle, time_s=tt, speed_mps=np.interp(tt, t, cycle.speed_mps),
                               grade=np.interp(tt, t, cycle.grade), phase=phase)


def _run_once(model: str, params: VehicleParams, cycle: Cycle, gear_strategy: Any,
              scene: str | os.PathLike[str] | None, options: dict[str, Any]) -> RunResult:
    if model == "backward":
        from twin.backward import run_backward

        return run_backward(params, cycle, gear_strategy, **options)
    if scene is None:
        raise TwinInputError("scene: the forward model needs a scene (e.g. 'dyno' or scenes/dyno.xml)")
    return forward_module().run_forward(params, cycle, scene=scene, gear_strategy=gear_strategy, **options)


def run_model(model: str, params: VehicleParams, cycle: Cycle, gear_strategy: Any = None,
              scene: str | os.PathLike[str] | None = DEFAULT_SCENE, *, pack_end: str = "stop",
              **options: Any) -> RunResult:
    """Run one model on one cycle, ending the run where the pack stops the van (see the module).

    Args:
        model: 'backward' (`twin.backward.run_backward`) or 'forward' (`twin.forward.run_forward`).
        params: validated parameters (final ratio included).
        cycle: the speed trace (with its grade).
        gear_strategy: a strategy name or object; None = the parameter file's.
        scene: MJCF scene of the forward model (ignored by the backward model).
        pack_end: 'stop' or 'keep' (the module says what each does).
        **options: passed to the model's run function (`repair=` for the backward model,
            `record_trajectory=`, `progress=` for the forward one).

    Returns:
        The model's RunResult (`.summary`, `.series`).

    Raises:
        TwinInputError: unknown model, missing forward model or scene, a pack at its cut-off from the start.
        SimulationError: an energy audit that does not close.
    """
    check_model(model)
    if pack_end not in PACK_END_RULES:
        raise TwinInputError(f"pack_end: unknown rule {pack_end!r} (valid: {', '.join(PACK_END_RULES)})")
    res = _run_once(model, params, cycle, gear_strategy, scene, options)
    end = find_pack_end(res.series, params.battery.soc_min)
    if pack_end == "keep":
        if end is None:
            require_audit(res.summary)
        return res
    ended = None
    if end is not None:
        k, reason = end
        t_end = float(res.series["time_s"][k])
        if t_end <= float(cycle.time_s[0]) + _START_TOL_S:
            raise TwinInputError(f"the pack is at its cut-off from the start ({reason} at t = {t_end:g} s, SOC "
                                 f"{params.battery.soc_initial:g}): nothing can be driven")
        res = _run_once(model, params, truncate_cycle(cycle, t_end), gear_strategy, scene, options)
        ended = {"reason": reason, "time_s": t_end, "cycle_duration_s": float(cycle.duration_s),
                 "distance_km": float(res.summary["distance_km"])}
        res.summary["warnings"].append(f"the run ended early at t = {t_end:.1f} s ({ended['distance_km']:.2f} km), "
                                       f"where the pack reached its limit: {reason}")
    res.summary["ended_early"] = ended
    require_audit(res.summary)
    return res


# ------------------------------------------------------------------------------------------ constant speed


def constant_speed_cycle(speed_kmh: float, duration_s: float = STEADY_DURATION_S) -> Cycle:
    """A level trace at one speed from t = 0 to `duration_s`, one sample per second.

    Raises:
        TwinInputError: a speed <= 0 or a duration < 1 s.
    """
    if not speed_kmh > 0.0:
        raise TwinInputError(f"constant speeds must be > 0 km/h, got {speed_kmh:g}")
    if duration_s < 1.0:
        raise TwinInputError(f"the constant-speed run must last at least 1 s, got {duration_s:g}")
    t = np.arange(0.0, float(duration_s) + 0.5, 1.0)
    return Cycle(name=f"steady_{speed_kmh:g}kmh", time_s=t, speed_mps=np.full(t.size, speed_kmh * KPH_TO_MPS),
                 source="constant speed")


def steady_point(model: str, params: VehicleParams, speed_kmh: float, gear: int, scene: str = DEFAULT_SCENE,
                 duration_s: float = STEADY_DURATION_S) -> dict[str, Any]:
    """One constant-speed run in a fixed gear: status ('ok', 'overspeed', 'cannot hold'), energies, efficiency
    (wheel over battery terminals), mean motor speed and torque (what the steady study and the targets read)."""
    res = run_model(model, params, constant_speed_cycle(speed_kmh, duration_s), f"fixed:{gear}", scene)
    s, se = res.summary, res.series
    over = bool(s.get("backward", {}).get("trace", {}).get("overspeed_s", 0.0) > 0.0)
    inf = float(s["trace"]["infeasible_s"])
    status = "overspeed" if over else ("cannot hold" if inf > 0.0 else "ok")
    ok = status == "ok"
    e_term = float(s["energy_battery_terminal_net_wh"])
    e_wheel = float(s["energy_wheel_positive_wh"])
    return {
        "fr": float(params.driveline.final_drive_ratio), "speed_kmh": float(speed_kmh), "gear": int(gear),
        "status": status,
        "energy_battery_wh": e_term if ok else None,
        "energy_cells_wh": float(s["energy_battery_net_wh"]) if ok else None,
        "energy_wheel_wh": e_wheel if ok else None,
        "efficiency": e_wheel / e_term if ok and e_term > 0 else None,
        "motor_speed_rpm": (float(np.mean(se["motor_speed_rad_s"])) * RAD_S_TO_RPM
                            if "motor_speed_rad_s" in se else None),
        "motor_torque_nm": float(np.mean(se["motor_torque_nm"])) if ok and "motor_torque_nm" in se else None,
        "infeasible_s": inf,
    }
