"""Model against test: the twin driven along a measured run's driven speed, compared sample by sample.

The speed the van actually did becomes a `twin.cycles.Cycle` (averaged over `smooth_s` so that sensor
noise does not become acceleration, and below 0.5 km/h read as standstill; the backward model then takes it in `step_s` intervals, its native
1 s); the logged gears, where the file has them, are carried into either model as a
`twin.gears.Prescribed` table. The backward model runs without trace repair: the van did drive this
trace.

Comparison (on the measured samples: the model's step values are held over each of its steps and read
at the measured time stamps; a channel's dropouts are left out on both sides):

* energies at the battery terminals (discharge, regeneration, net) and at the wheels (positive,
  negative), per run and per phase, test vs model and their difference in %;
* SOC at the end (and its change);
* per sample: battery power, current and wheel force: RMSE, bias (model - test), R^2, the largest
  error and when. Wheel force is compared above 1 m/s only (force from power is undefined at rest).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from twin.config import VehicleParams
from twin.cycles import Cycle
from twin.errors import TwinInputError
from twin.gears import Prescribed
from twin.lab.measured import STANDSTILL_NOISE_KPH, WHEEL_FORCE_MIN_SPEED_MPS, MeasuredRun, builtin_cycle_gears
from twin.runs import check_model, run_model
from twin.units import J_TO_WH, KPH_TO_MPS, MPS_TO_KPH

SAMPLE_QUANTITIES = ("battery_power_w", "battery_current_a", "wheel_force_n")
SAMPLE_LABELS = {"battery_power_w": ("battery power", "kW", 1e-3), "battery_current_a": ("battery current", "A", 1.0),
                 "wheel_force_n": ("wheel force", "N", 1.0)}
"""How the plots name each compared quantity: words, the unit shown and the factor from the column's unit."""


def moving_average(t: np.ndarray, x: np.ndarray, window_s: float) -> np.ndarray:
    """Centred moving average over `window_s` (in samples of the median step; edges use what there is)."""
    step = float(np.median(np.diff(t)))
    n = int(round(window_s / step))
    if n < 2:
        return np.asarray(x, dtype=float).copy()
    n += 1 - n % 2  # odd, so that it is centred
    k = np.ones(n)
    num = np.convolve(x, k, mode="same")
    den = np.convolve(np.ones_like(x), k, mode="same")
    return num / den


def driven_cycle(run: MeasuredRun, smooth_s: float, step_s: float | None) -> Cycle:
    """The measured driven speed (and grade) as a cycle, smoothed and optionally resampled."""
    v = moving_average(run.time_s, run.speed_mps, smooth_s) if smooth_s > 0 else run.speed_mps
    v = np.where(v < STANDSTILL_NOISE_KPH * KPH_TO_MPS, 0.0, v)  # at rest: sensor noise is not motion
    grade = run.channels.get("grade")
    grade = np.nan_to_num(grade, nan=0.0) if grade is not None else None
    cyc = Cycle(name=run.name, time_s=run.time_s, speed_mps=np.maximum(v, 0.0), grade=grade, phase=run.phase,
                source=run.source)
    if step_s is not None and step_s > run.step_s * 1.0001:
        cyc = cyc.resample(step_s)
    return cyc


def gear_strategy_for(run: MeasuredRun, params: VehicleParams, fallback: str | None) -> tuple[Any, str]:
    """The gears to drive: the logged ones, else the sidecar cycle's prescribed ones, else `fallback`."""
    n_gears = len(params.driveline.gear_ratios)
    table = run.gear_table()
    if table is not None:
        if table.max_gear > n_gears:
            raise TwinInputError(f"measured run '{run.source}': column 'gear' has gear {table.max_gear}, the van has "
                                 f"{n_gears}")
        return Prescribed(table), "logged"
    table = builtin_cycle_gears(run)
    if table is not None and fallback in (None, "auto"):
        if table.end_s >= run.time_s[-1]:
            return Prescribed(table), f"prescribed by {run.sidecar['cycle']}"
    return fallback, "strategy"


def run_measured(run: MeasuredRun, params: VehicleParams, model: str, scene: str | Path, smooth_s: float,
              step_s: float, gears: str | None = None, lookahead_s: float | None = 0.0) -> tuple[Any, str]:
    """Run `model` on the run's driven speed; returns (RunResult, where the gears came from).

    The forward model's driver looks `lookahead_s` ahead (None: the parameter file's): 0 by default,
    since the trace is what the van did, not a target to anticipate (with the file's 0.5 s the model
    van drives about 0.45 s ahead of the measured one).
    """
    strategy, gear_source = gear_strategy_for(run, params, gears)
    check_model(model)
    if model == "backward":
        cyc = driven_cycle(run, smooth_s, step_s)
        return run_model(model, params, cyc, strategy, pack_end="keep", repair=False), gear_source
    cyc = driven_cycle(run, smooth_s, None)
    if lookahead_s is not None:
        from dataclasses import replace

        params = params.replace(driver=replace(params.driver, lookahead_s=float(lookahead_s)))
    return run_model(model, params, cyc, strategy, scene, pack_end="keep", record_trajectory=False), gear_source


def hold_index(model_t: np.ndarray, model_dt: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(the model step that holds each time of `t`, whether `t` lies inside the model's run)."""
    k = np.searchsorted(model_t, t, side="right") - 1
    inside = (k >= 0) & (t <= model_t[-1] + model_dt[-1] + 1e-9)
    return np.flatnonzero(inside), np.clip(k[inside], 0, len(model_t) - 1)


def _hold(index: tuple[np.ndarray, np.ndarray], values: np.ndarray, n: int) -> np.ndarray:
    """Model step values held over each step, read at the `n` times of `index` (NaN outside the run)."""
    out = np.full(n, np.nan)
    out[index[0]] = np.asarray(values, dtype=float)[index[1]]
    return out


def _steps(s: dict[str, np.ndarray]) -> np.ndarray:
    t = np.asarray(s["time_s"], dtype=float)
    return np.asarray(s["dt_s"], dtype=float) if "dt_s" in s else np.full(t.shape, float(np.median(np.diff(t))))


def sample_weights_s(t: np.ndarray) -> np.ndarray:
    """Each sample's share of time (trapezoid rule weights), s."""
    w = np.zeros_like(t)
    d = np.diff(t)
    w[:-1] += 0.5 * d
    w[1:] += 0.5 * d
    return w


def sample_stats(t: np.ndarray, test: np.ndarray, model: np.ndarray, mask: np.ndarray | None = None) -> dict[str, Any]:
    """RMSE, bias (model - test), R^2 and the largest error with its time, over the valid samples."""
    ok = np.isfinite(test) & np.isfinite(model)
    if mask is not None:
        ok &= mask
    n = int(ok.sum())
    if n < 3:
        return {"n": n}
    e = model[ok] - test[ok]
    y = test[ok]
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    k = int(np.argmax(np.abs(e)))
    return {"n": n, "rmse": float(np.sqrt(np.mean(e * e))), "bias": float(e.mean()),
            "r2": 1.0 - float(np.sum(e * e)) / ss_tot if ss_tot > 0 else float("nan"),
            "max_abs_error": float(abs(e[k])), "max_error_at_s": float(t[ok][k]), "test_rms": float(np.sqrt(np.mean(y * y)))}


def _energies_wh(p: np.ndarray, w: np.ndarray, prefix: str) -> dict[str, float]:
    ok = np.isfinite(p)
    pe = np.where(ok, p, 0.0) * w * J_TO_WH
    if prefix == "battery":
        return {"battery_discharge_wh": float(pe[pe > 0].sum()), "battery_regen_wh": float(pe[pe < 0].sum()),
                "battery_net_wh": float(pe.sum())}
    return {"wheel_positive_wh": float(pe[pe > 0].sum()), "wheel_negative_wh": float(pe[pe < 0].sum())}


SIZE_COMPARED = ("battery_regen_wh", "wheel_negative_wh")
"""Energies that are negative by the sign convention (regeneration, braking at the wheels): their `diff_pct`
compares sizes, so that + is more regeneration (braking) than the test and - less; `diff` stays model - test."""


def _diff(test: float, model: float, by_size: bool = False) -> dict[str, float | None]:
    d = model - test
    rel = abs(model) - abs(test) if by_size else d
    return {"test": test, "model": model, "diff": d,
            "diff_pct": 100.0 * rel / abs(test) if abs(test) > 1e-9 else None}


def result_index(run: MeasuredRun, result: Any) -> tuple[np.ndarray, np.ndarray]:
    """`hold_index` of a model result at the run's measured times."""
    s = result.series
    return hold_index(np.asarray(s["time_s"], dtype=float), _steps(s), run.time_s)


def test_channels(run: MeasuredRun) -> dict[str, np.ndarray | None]:
    """The test side of the comparison, per quantity (None where the run lacks it)."""
    return {"battery_power_w": run.battery_power_w(), "battery_current_a": run.channels.get("battery_current_a"),
            "wheel_power_w": run.wheel_power_w(), "wheel_force_n": run.wheel_force_n(WHEEL_FORCE_MIN_SPEED_MPS)}


def model_at_samples(run: MeasuredRun, result: Any,
                     index: tuple[np.ndarray, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """The model side at the measured samples (its step values held, see `hold_index`; `index` None:
    `result_index`)."""
    s = result.series
    index = result_index(run, result) if index is None else index
    n = run.time_s.size
    model = {
        "speed_mps": _hold(index, s["speed_mps"], n),
        "battery_power_w": _hold(index, s["battery_terminal_power_w"], n),
        "battery_current_a": _hold(index, s["battery_current_a"], n),
        "wheel_power_w": _hold(index, s["wheel_power_w"], n),
        "battery_soc": _hold(index, s["battery_soc"], n),
    }
    # wheel force: with a logged force, the model's own (power / its speed); with force derived from the
    # logged power, the model's the same way (power / the logged speed), so that both share one divisor
    v_div = model["speed_mps"] if run.has("wheel_force_n") else run.speed_mps
    model["wheel_force_n"] = np.where(v_div >= WHEEL_FORCE_MIN_SPEED_MPS,
                                      model["wheel_power_w"] / np.maximum(v_div, WHEEL_FORCE_MIN_SPEED_MPS), np.nan)
    return model


def compare(run: MeasuredRun, result: Any) -> dict[str, Any]:
    """Every validation figure of one run against one model result (see the module docstring)."""
    t = run.time_s
    w = sample_weights_s(t)
    v = run.speed_mps
    model = model_at_samples(run, result)
    test = test_channels(run)

    def energies(mask: np.ndarray) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key, prefix in (("battery_power_w", "battery"), ("wheel_power_w", "wheel")):
            if test[key] is None:
                continue
            valid = mask & np.isfinite(test[key]) & np.isfinite(model[key])
            te = _energies_wh(np.where(valid, test[key], np.nan), w, prefix)
            me = _energies_wh(np.where(valid, model[key], np.nan), w, prefix)
            out.update({k: _diff(te[k], me[k], by_size=k in SIZE_COMPARED) for k in te})
        return out

    everywhere = np.ones(t.shape, dtype=bool)
    figures: dict[str, Any] = {"energy": energies(everywhere), "samples": {}}
    for q in SAMPLE_QUANTITIES:
        if test[q] is not None:
            mask = v >= WHEEL_FORCE_MIN_SPEED_MPS if q == "wheel_force_n" else None
            figures["samples"][q] = sample_stats(t, test[q], model[q], mask)
    soc_t = run.channels.get("soc")
    if soc_t is not None:
        ok = np.isfinite(soc_t) & np.isfinite(model["battery_soc"])
        if ok.any():
            i0, i1 = np.flatnonzero(ok)[[0, -1]]
            figures["soc"] = {"end": _diff(float(soc_t[i1]), float(model["battery_soc"][i1])),
                              "change": _diff(float(soc_t[i1] - soc_t[i0]),
                                              float(model["battery_soc"][i1] - model["battery_soc"][i0]))}
    phases = []
    labels = np.asarray(run.phase, dtype=object)
    if any(run.phase):
        seen: list[str] = []
        for lab in run.phase:
            if lab and lab not in seen:
                seen.append(lab)
        for lab in seen:
            mask = labels == lab
            idx = np.flatnonzero(mask)
            phases.append({"phase": lab, "start_s": float(t[idx[0]]), "end_s": float(t[idx[-1]]),
                           "energy": energies(mask)})
    figures["phases"] = phases
    figures["series"] = {"time_s": t, "test": test, "model": model}
    return figures


DEFAULT_SMOOTH_S = {"backward": 1.0, "forward": 0.5}
"""Speed averaging per model: one backward interval; half a second for the forward driver's feed-forward."""


def validate_run(run: MeasuredRun, params: VehicleParams, model: str = "backward", scene: str | Path = "scenes/dyno.xml",
                 smooth_s: float | None = None, step_s: float = 1.0, gears: str | None = None,
                 lookahead_s: float | None = 0.0) -> dict[str, Any]:
    """Run the model on one measured run and compare; the result's 'series' key holds the arrays for plots.

    `smooth_s` None takes `DEFAULT_SMOOTH_S` of the model; see `run_measured` for `lookahead_s`.
    """
    if smooth_s is None:
        smooth_s = DEFAULT_SMOOTH_S.get(model, 1.0)
    result, gear_source = run_measured(run, params, model, scene, smooth_s, step_s, gears, lookahead_s)
    fig = compare(run, result)
    v_model = fig["series"]["model"]["speed_mps"]
    speed_rmse_kmh = float(np.sqrt(np.nanmean((v_model - run.speed_mps) ** 2))) * MPS_TO_KPH
    fig.update({
        "run": run.name, "source": run.source, "sidecar": run.sidecar_path, "model": model,
        "gears": f"{gear_source} ({result.summary['gear_strategy']})",
        "final_ratio": float(params.driveline.final_drive_ratio), "mass_kg": float(params.vehicle.mass_kg),
        "duration_s": run.duration_s, "sample_rate_hz": 1.0 / run.step_s,
        "dropouts": run.dropouts, "ignored_columns": list(run.ignored),
        "ambient_c": run.sidecar.get("ambient_c"),
        "model_warnings": list(result.summary.get("warnings", [])),
        "speed_smoothing_s": float(smooth_s),
        "model_speed_rmse_kmh": speed_rmse_kmh,
    })
    return fig


# ------------------------------------------------------------------------------------------- text and plots

_ROWS = (("battery_discharge_wh", "battery discharge [Wh]"), ("battery_regen_wh", "battery regeneration [Wh]"),
         ("battery_net_wh", "battery net [Wh]"), ("wheel_positive_wh", "wheel positive [Wh]"),
         ("wheel_negative_wh", "wheel negative [Wh]"))


def _pct(x: float | None) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:+.2f} %"


def table_text(figs: list[dict[str, Any]]) -> str:
    """A model-vs-test table per run and phase (the study's Fig. 14 style), then the per-sample errors."""
    lines = []
    for f in figs:
        lines.append(f"{f['run']}: {f['model']} model, final ratio {f['final_ratio']:g}, gears {f['gears']}, "
                     f"{f['duration_s']:.0f} s at {f['sample_rate_hz']:.3g} Hz")
        for ch, d in f["dropouts"].items():
            lines.append(f"  dropouts in {ch}: {d['seconds']:.2f} s ({d['samples']} samples, {d['stretches']} "
                         f"stretches), left out of the comparison")
        lines.append("  model vs test: + the model has more of it than the test, - less (regeneration and braking "
                     "by their size)")
        lines.append(f"  {'part':<14} {'quantity':<27} {'test':>10} {'model':>10} {'model vs test':>14}")
        blocks = [("whole run", f["energy"])] + [(p["phase"], p["energy"]) for p in f["phases"]]
        for part, en in blocks:
            for key, label in _ROWS:
                if key in en:
                    e = en[key]
                    lines.append(f"  {part:<14} {label:<27} {e['test']:10.1f} {e['model']:10.1f} {_pct(e['diff_pct']):>14}")
        if "soc" in f:
            e = f["soc"]["end"]
            lines.append(f"  {'whole run':<14} {'SOC end [%]':<27} {100 * e['test']:10.2f} {100 * e['model']:10.2f} "
                         f"{100 * e['diff']:+11.2f} pt")
        lines.append(f"  {'per sample':<14} {'RMSE':>10} {'bias':>10} {'R^2':>8} {'largest':>10} {'at [s]':>8}")
        for q, st in f["samples"].items():
            if st.get("n", 0) >= 3:
                lines.append(f"  {q:<14} {st['rmse']:10.2f} {st['bias']:+10.2f} {st['r2']:8.4f} "
                             f"{st['max_abs_error']:10.1f} {st['max_error_at_s']:8.1f}")
        for wtext in f["model_warnings"]:
            lines.append(f"  model warning: {wtext}")
    return "\n".join(lines)


def overlay_figure(f: dict[str, Any]):  # noqa: ANN201 - matplotlib Figure
    """Measured vs model battery and wheel power over time (the study's Fig. 9 style)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = f["series"]
    t = s["time_s"]
    fig, axes = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True)
    for ax, key, title in ((axes[0], "battery_power_w", "battery power"), (axes[1], "wheel_power_w", "wheel power")):
        if s["test"].get(key) is not None:
            ax.plot(t, s["test"][key] / 1000.0, lw=0.8, color="0.3", label="test")
        ax.plot(t, s["model"][key] / 1000.0, lw=0.8, color="tab:red", label=f"model ({f['model']})")
        ax.set_ylabel(f"{title} [kW]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", fontsize=8)
    axes[1].set_xlabel("time [s]")
    axes[0].set_title(f"{f['run']}: test vs model")
    fig.tight_layout()
    return fig


def residual_figure(f: dict[str, Any]):  # noqa: ANN201 - matplotlib Figure
    """Model minus test over time for battery power, current and wheel force."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = f["series"]
    t = s["time_s"]
    qs = [q for q in SAMPLE_QUANTITIES if s["test"].get(q) is not None]
    fig, axes = plt.subplots(max(1, len(qs)), 1, figsize=(10, 1.9 * max(1, len(qs)) + 0.8), sharex=True, squeeze=False)
    for ax, q in zip(axes[:, 0], qs):
        words, unit, factor = SAMPLE_LABELS[q]
        ax.plot(t, (s["model"][q] - s["test"][q]) * factor, lw=0.6, color="tab:blue")
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.set_ylabel(f"{words} [{unit}]\nmodel - test", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].set_title(f"{f['run']}: residuals")
    fig.tight_layout()
    return fig


def public(f: dict[str, Any]) -> dict[str, Any]:
    """The figures without the arrays (what validation.json and --json carry)."""
    return {k: v for k, v in f.items() if k != "series"}
