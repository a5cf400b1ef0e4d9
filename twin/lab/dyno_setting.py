"""Dyno road-load setting: the coefficients the dyno's absorber is set to, so that the van on the rollers
coasts down as the target road load says (UN GTR 15 Annex 4 §8.1, iterative method; SAE J2264).

On a chassis dyno the force that decelerates a coasting van is the absorber's setting plus the van's own
losses on the rollers (tyre/roller contact, wheel and driveline bearings in neutral, and whatever the
rollers' bearings lose). The target is the road load measured on the road (`twin coastdown`). The
procedure, with coefficient triples (f0 [N], f1 [N/(m/s)], f2 [N/(m/s)^2], the parameter file's units):

0. a first coast-down on the dyno at a known setting S_0, fitted to M_0 by the speed bands of
   `twin.lab.coastdown`: either a measured run (the setting it was made at is given) or the twin's dyno
   scene at GTR 15's single-axis start S_0 = (0.5 A_t, 0.2 B_t, C_t). The van's loss is L = M_0 - S_0;
1. S_1 = T - L (the same as GTR 15's update S_1 = S_0 + (T - M_0));
2. coast the twin's van down on its dyno scene (the forward MuJoCo model, neutral) at S_k, fit M_k;
3. if |M_k(v_j) - T(v_j)| <= tolerance (10 N) at every reference speed v_j the coast covers, S_k is the
   setting; else S_{k+1} = S_k - (M_k - T) and back to 2, at most `MAX_ITERATIONS` times.

With a measured run the simulated van must lose what the measured one lost: the part of the measured
loss that the scene does not have (measured M_0 minus the scene's coast at the same S_0) is added as a
drag at the driven wheels (`twin.forward.coastdown(wheel_drag=...)`). Without one, the scene's own
physics is the van's loss: its joints' damping and friction, read from the MJCF (the shipped dyno scene
has none, so there the setting differs from the target only by what the speed-band fit itself makes of
a coast).

GTR 15 asks for two consecutive coast-downs within the tolerance on a real dyno; the twin's coast is
deterministic (a second one at the same setting repeats the first to the last digit), so one stands for
both.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from twin.lab.coastdown import TOLERANCE_N, fit_coastdown
from twin.config import VehicleParams
from twin.errors import TwinInputError, param
from twin.physics.road_load import RoadLoadCoefficients, road_load_coefficients, road_load_force_n
from twin.units import KPH_TO_MPS

KEYS = ("f0_n", "f1_n_per_mps", "f2_n_per_mps2")
"""The coefficients' keys, as in the parameter file's `road_load` (SI: v in m/s)."""
GTR_INITIAL_SETTING = (0.5, 0.2, 1.0)
"""GTR 15 Annex 4 §8.1 start on a single-axis dyno (the twin's: one roller shaft): A_d = 0.5 A_t,
B_d = 0.2 B_t, C_d = C_t."""
COAST_FROM_KPH = 125.0
"""The simulated coast starts here (above the 110 km/h band of a van with a top speed of 117 km/h) ..."""
COAST_TO_KPH = 12.0
"""... and ends here (below the 20 km/h band): reference speeds 20 ... 110 km/h."""
MAX_ITERATIONS = 6
"""Corrections before the procedure gives up (the twin's dyno is linear in the setting: one is usual)."""


def _vec(c: RoadLoadCoefficients) -> np.ndarray:
    return np.array([c.f0_n, c.f1_n_per_mps, c.f2_n_per_mps2], dtype=float)


def _coef(x: np.ndarray) -> RoadLoadCoefficients:
    return RoadLoadCoefficients(*(float(a) for a in x))


def _named(x: np.ndarray) -> dict[str, float]:
    return {k: float(a) for k, a in zip(KEYS, x)}


# ----------------------------------------------------------------------------------------------- input


def read_coefficients(text: str, flag: str, params: VehicleParams, *, kmh_units: bool = False,
                      setting: bool = False) -> tuple[RoadLoadCoefficients, str]:
    """Coefficients F0,F1,F2 from a command-line value: three numbers, or a YAML file in parameter-file form.

    Args:
        text: 'F0,F1,F2' (N, N/(m/s), N/(m/s)^2; with `kmh_units` N, N/(km/h), N/(km/h)^2), or a path to
            a parameter file (its road load, nulls derived from the van as always), a `road_load:` block
            (e.g. written by `twin coastdown --out`) or, with `setting`, a `dyno_set:` block (written by
            `twin dyno-setting --out`). Files are always in SI units.
        flag: the option's name, for messages.
        params: the van (what a null coefficient is derived from).
        setting: a dyno setting: numbers and a `dyno_set:` block may be negative (the absorber can
            drive the rollers); a road load (and a `road_load:` block) has each coefficient >= 0, as the
            parameter file requires.

    Returns:
        The coefficients and a short description of where they came from.

    Raises:
        TwinInputError: one line naming the option and the problem.
    """
    from twin.config import load_vehicle, params_from_mapping, read_yaml, to_dict

    s = text.strip()
    path = Path(s)
    if not s:
        raise TwinInputError(f"{flag} needs three coefficients F0,F1,F2 or a YAML file, got an empty value")
    if path.is_file() or path.suffix.lower() in (".yaml", ".yml"):
        raw = read_yaml(path, f"{flag} file")
        if not isinstance(raw, dict):
            raise TwinInputError(f"{flag} file '{path}' must hold a mapping (parameter-file form)")
        if "schema_version" in raw:  # a whole parameter file: its road load
            return road_load_coefficients(load_vehicle(path)), f"road_load of {path}"
        blocks = ("road_load", "dyno_set") if setting else ("road_load",)
        found = [b for b in blocks if b in raw]
        if len(found) != 1 or len(raw) != 1:
            raise TwinInputError(f"{flag} file '{path}' must hold one {' or '.join(blocks)} block (parameter-file "
                                 f"form), found {', '.join(map(str, raw)) or 'nothing'}")
        block, source = raw[found[0]], f"{found[0]} of {path}"
        free = found[0] == "dyno_set"
    else:
        parts = s.split(",")
        if len(parts) != 3:
            raise TwinInputError(f"{flag} '{s}' is neither three numbers F0,F1,F2 nor a file that exists")
        try:
            vals = [float(x) for x in parts]
        except ValueError:
            raise TwinInputError(f"{flag} expects three numbers F0,F1,F2, got '{s}'") from None
        rl = RoadLoadCoefficients.from_kph(*vals) if kmh_units else RoadLoadCoefficients(*vals)
        block = dict(zip(KEYS, _vec(rl).tolist()))
        source = f"{flag} {s}" + (" (N, N/(km/h), N/(km/h)^2)" if kmh_units else "")
        free = setting
    if not isinstance(block, dict) or set(block) != set(KEYS):
        raise TwinInputError(f"{flag} ({source}): needs exactly the keys {', '.join(KEYS)}")
    if free:  # a setting: any finite numbers
        for k in KEYS:
            x = block[k]
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                raise TwinInputError(f"{flag} ({source}): {k} must be a finite number, got {x!r}")
        return RoadLoadCoefficients(*(float(block[k]) for k in KEYS)), source
    raw_params = to_dict(params)
    raw_params["road_load"] = block
    try:  # the parameter file's own checks: numbers, finite, >= 0; null = derived from the van
        checked = params_from_mapping(raw_params, base_dir=params.base_dir)
    except TwinInputError as exc:
        raise TwinInputError(f"{flag} ({source}): {exc}") from None
    return road_load_coefficients(checked), source


def coast_time_s(c: RoadLoadCoefficients, m_eq_kg: float, v0_kph: float, v1_kph: float) -> float:
    """Time a van of m_eq takes to coast from v0 to v1 under the force f0 + f1 v + f2 v^2 alone, s
    (dt = m dv / F, trapezoidal over 1000 speeds; inf where the force is not positive)."""
    v = np.linspace(v1_kph, v0_kph, 1001) * KPH_TO_MPS
    f = road_load_force_n(v, c)
    if np.any(f <= 0.0):
        return math.inf
    g = m_eq_kg / f
    return float(np.sum(0.5 * (g[1:] + g[:-1]) * np.diff(v)))


# ----------------------------------------------------------------------------------------------- the procedure


def check_inputs(params: VehicleParams, target: RoadLoadCoefficients, scene: str | Path,
                 measured_set: RoadLoadCoefficients | None = None, v0_kph: float = COAST_FROM_KPH,
                 v1_kph: float = COAST_TO_KPH) -> None:
    """What `dyno_setting` needs, checked before any coast: a dyno scene, and a target and first setting
    that coast the van from v0 to v1 within `twin.forward.model.COAST_MAX_S`.

    Raises:
        TwinInputError: one line naming the problem.
    """
    from twin.forward.model import COAST_MAX_S
    from twin.forward.sim import build_model
    from twin.physics.vehicle import neutral_equivalent_mass_kg

    if not v0_kph > v1_kph:
        raise TwinInputError(f"the coast must start above its end speed, got {v0_kph:g} -> {v1_kph:g} km/h")
    kind = build_model(scene, params, physics_only=True)[1].kind
    if kind != "dyno":
        raise TwinInputError(f"scene '{scene}' is a {kind} scene: the dyno setting needs a dyno scene (rollers and "
                             "an absorber)")
    m_eq = neutral_equivalent_mass_kg(params)
    first = _coef(_start(target, measured_set))
    for what, c in (("the target", target), ("the first setting", first)):
        if coast_time_s(c, m_eq, v0_kph, v1_kph) > COAST_MAX_S:
            raise TwinInputError(f"{what} ({', '.join(f'{x:g}' for x in _vec(c))}) does not coast the van from "
                                 f"{v0_kph:g} to {v1_kph:g} km/h within {COAST_MAX_S:g} s; a road load is some "
                                 "hundred newtons (f0 > 0 or f2 > 0)")


def _start(target: RoadLoadCoefficients, measured_set: RoadLoadCoefficients | None) -> np.ndarray:
    """S_0: the measured run's setting, else GTR 15's single-axis start."""
    return _vec(target) * np.array(GTR_INITIAL_SETTING) if measured_set is None else _vec(measured_set)


def simulated_coast(params: VehicleParams, scene: str | Path, setting: RoadLoadCoefficients,
                    wheel_drag: RoadLoadCoefficients | None = None, v0_kph: float = COAST_FROM_KPH,
                    v1_kph: float = COAST_TO_KPH) -> dict[str, Any]:
    """A coast-down of the twin's van on a dyno scene with the absorber at `setting`, fitted by the speed
    bands (`twin.lab.coastdown.fit_coastdown`, the van's equivalent mass in neutral).

    Raises:
        TwinInputError: a coast that covers fewer than 4 bands.
    """
    from twin.forward import coastdown

    cd = coastdown(params, scene, v0_kph, v1_kph, road=setting, wheel_drag=wheel_drag)
    return fit_coastdown([(cd["time_s"], cd["speed_mps"], "simulated coast-down on the dyno")],
                         cd["m_eq_neutral_kg"])


def _row(k: int, source: str, setting: np.ndarray, fit: dict[str, Any], target: np.ndarray,
         tolerance_n: float) -> dict[str, Any]:
    """One iteration: the setting, the coast's coefficients, their errors against the target."""
    coast = np.array([fit["coefficients"][key] for key in KEYS])
    speeds = [float(b["speed_kmh"]) for b in fit["bands"]]
    v = np.array(speeds) * KPH_TO_MPS
    err = road_load_force_n(v, _coef(coast)) - road_load_force_n(v, _coef(target))
    j = int(np.argmax(np.abs(err)))
    return {"iteration": k, "source": source, "set": _named(setting), "coast": _named(coast),
            "loss": _named(coast - setting), "errors_n": {f"{s:g}": float(e) for s, e in zip(speeds, err)},
            "worst_error_n": float(err[j]), "worst_speed_kmh": speeds[j],
            "within_tolerance": bool(np.max(np.abs(err)) <= tolerance_n)}


def dyno_setting(params: VehicleParams, target: RoadLoadCoefficients, scene: str | Path = "dyno", *,
                 measured_fit: dict[str, Any] | None = None, measured_set: RoadLoadCoefficients | None = None,
                 tolerance_n: float = TOLERANCE_N, max_iterations: int = MAX_ITERATIONS,
                 v0_kph: float = COAST_FROM_KPH, v1_kph: float = COAST_TO_KPH) -> dict[str, Any]:
    """The dyno set coefficients for a target road load, by the iterative method (module docstring).

    Args:
        params: the van.
        target: the road load the van on the dyno must coast down with (T).
        scene: the dyno scene the coasts are simulated on.
        measured_fit: a measured coast-down of the van on the dyno (`fit_coastdown`'s result), made with
            the dyno set to `measured_set`; None: the twin's scene provides the van's losses.
        tolerance_n: largest |M(v_j) - T(v_j)| accepted at a reference speed, N.
        max_iterations: corrections before giving up.
        v0_kph, v1_kph: the simulated coasts' start and end speed.

    Returns:
        `iterations` (one row per coast: setting, coast coefficients, loss, errors per reference speed,
        the worst and where), `converged`, `n_corrections`, `set` (the last setting: the result when
        converged), `vehicle_loss`, and with a measured run `scene_loss` and `wheel_drag`.

    Raises:
        TwinInputError: what `check_inputs` refuses, a measured run without its setting.
    """
    from twin.physics.vehicle import neutral_equivalent_mass_kg

    if (measured_fit is None) != (measured_set is None):
        raise TwinInputError(f"a measured coast-down needs the setting the dyno had during it ({param('measured_set')})")
    check_inputs(params, target, scene, measured_set, v0_kph, v1_kph)
    t = _vec(target)
    start = _start(target, measured_set)
    m_eq = neutral_equivalent_mass_kg(params)
    out: dict[str, Any] = {"target": _named(t), "tolerance_n": float(tolerance_n), "scene": str(scene),
                           "coast": {"from_kmh": float(v0_kph), "to_kmh": float(v1_kph), "m_eq_kg": m_eq,
                                     "control_dt_s": float(params.simulation.control_dt_s)}}
    wheel_drag = None
    if measured_fit is None:
        first = simulated_coast(params, scene, _coef(start), None, v0_kph, v1_kph)
        rows = [_row(0, "simulated", start, first, t, tolerance_n)]
        out["start"] = "GTR 15 Annex 4 §8.1 single-axis start: 0.5 f0, 0.2 f1, 1.0 f2 of the target"
    else:
        rows = [_row(0, "measured", start, measured_fit, t, tolerance_n)]
        own = simulated_coast(params, scene, _coef(start), None, v0_kph, v1_kph)
        own_c = np.array([own["coefficients"][k] for k in KEYS])
        meas_c = np.array([measured_fit["coefficients"][k] for k in KEYS])
        out["scene_loss"] = _named(own_c - start)
        wheel_drag = meas_c - own_c  # what the measured van lost beyond the scene's own losses
        out["wheel_drag"] = _named(wheel_drag)
        out["start"] = "the measured coast-down's setting"
    loss = np.array([rows[0]["coast"][k] for k in KEYS]) - start
    out["vehicle_loss"] = _named(loss)
    setting = t - loss
    drag = None if wheel_drag is None else _coef(wheel_drag)
    for k in range(1, max_iterations + 1):
        fit = simulated_coast(params, scene, _coef(setting), drag, v0_kph, v1_kph)
        row = _row(k, "simulated", setting, fit, t, tolerance_n)
        rows.append(row)
        if row["within_tolerance"]:
            break
        setting = setting - (np.array([row["coast"][key] for key in KEYS]) - t)
    last = rows[-1]
    out.update(iterations=rows, n_corrections=last["iteration"],
               converged=last["iteration"] >= 1 and last["within_tolerance"], set=dict(last["set"]),
               method="GTR 15 Annex 4 §8.1 iterative method: S_k+1 = S_k - (M_k - T), coasts fitted by the speed "
                      "bands of Annex 4 §4.3 (twin.lab.coastdown)")
    return out


def setting_yaml_text(result: dict[str, Any], target_source: str, loss_source: str) -> str:
    """The converged setting as a `dyno_set:` block in parameter-file form, with its provenance."""
    c, t, loss, last = result["set"], result["target"], result["vehicle_loss"], result["iterations"][-1]

    def triple(d: dict[str, float]) -> str:
        return ", ".join(f"{k} {d[k]:.6g}" for k in KEYS)

    lines = [f"# dyno set coefficients by `twin dyno-setting` ({result['method']})",
             f"# scene {result['scene']}; coasts from {result['coast']['from_kmh']:g} to "
             f"{result['coast']['to_kmh']:g} km/h in neutral, m_eq {result['coast']['m_eq_kg']:.1f} kg",
             f"# target ({target_source}): {triple(t)}",
             f"# van's own losses on the rollers ({loss_source}): {triple(loss)}",
             f"# converged after {result['n_corrections']} correction(s): worst |F_s - F_t| "
             f"{abs(last['worst_error_n']):.2f} N at {last['worst_speed_kmh']:g} km/h (tolerance "
             f"{result['tolerance_n']:g} N at every reference speed)",
             "# the absorber applies these (v in m/s); the van's own losses make up the rest of the target",
             "dyno_set:"]
    lines += [f"  {k}: {c[k]:.6g}" for k in KEYS]
    return "\n".join(lines) + "\n"
