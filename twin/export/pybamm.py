"""The pack's load handed to PyBaMM: a per-cell current profile from a run, and a PyBaMM run of it beside the twin.

`current_profile` needs numpy only; `run_cell_model` imports PyBaMM (the optional extra
``pip install -e '.[battery]'``).

The profile is what PyBaMM's drive-cycle input takes: time from 0 s, current per cell (pack current ÷
cells in parallel), positive = discharge, two columns ``Time [s],Current [A]``. The twin holds the pack
current constant over each control step; PyBaMM interpolates the points it is given linearly. So the
profile puts one point at the middle of every step (or of every ``--dt`` bin, whose value is the bin's
mean current, i.e. its charge ÷ its length) and one at each end, holding the first and the last value:
with equal steps the trapezoid of those points is exactly the sum of the steps' charges. The charge PyBaMM
passes therefore equals the twin's charge by construction, to the solver's tolerance; the voltages, and so
the energies, are PyBaMM's own.

The pack layout (cells in series and in parallel, the parameter set, the ambient) has its home in
``models/van/pybamm.yaml``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from twin.errors import TwinInputError, param
from twin.units import AS_TO_AH, ZERO_C_IN_K

PACK_FILE_NAME = "pybamm.yaml"
MODELS = ("SPMe", "DFN")
THERMAL = ("isothermal", "lumped")
_UNIFORM_REL = 1e-9  # steps that differ by less than this (relative) are equal
SOLVER_RTOL = 1e-6
SOLVER_ATOL = 1e-9


@dataclass(frozen=True)
class CellPack:
    """The pack as PyBaMM cells (`models/van/pybamm.yaml`).

    Attributes:
        parameter_set: PyBaMM parameter set name (e.g. "Chen2020").
        model: "SPMe" or "DFN".
        cells_in_series: cells in series.
        cells_in_parallel: cells in parallel.
        ambient_temperature_c: ambient and initial cell temperature [degC].
        thermal: PyBaMM thermal option, "isothermal" or "lumped".
        initial_soc: the cell's SOC at the start, in (0, 1]; None: the run's own.
        source: the file it was read from.
    """

    parameter_set: str
    model: str
    cells_in_series: int
    cells_in_parallel: int
    ambient_temperature_c: float
    thermal: str
    initial_soc: float | None = None
    source: str = ""

    @property
    def n_cells(self) -> int:
        """Cells in the pack."""
        return self.cells_in_series * self.cells_in_parallel


def default_pack_path() -> Path:
    """The shipped `models/van/pybamm.yaml`."""
    from twin.config import default_params_path

    return default_params_path().parent / PACK_FILE_NAME


def load_pack(path: str | Path | None = None) -> CellPack:
    """Read and check a pack file (default: the shipped one).

    Raises:
        TwinInputError: missing file, a missing or bad entry (one line naming it).
    """
    from twin.config import read_yaml

    p = Path(path) if path is not None else default_pack_path()
    raw = read_yaml(p, what="PyBaMM pack file")
    if not isinstance(raw, dict):
        raise TwinInputError(f"PyBaMM pack file '{p}' must hold a mapping")
    need = ("parameter_set", "model", "cells_in_series", "cells_in_parallel", "ambient_temperature_c", "thermal",
            "initial_soc")
    missing = [k for k in need if k not in raw]
    if missing:
        raise TwinInputError(f"PyBaMM pack file '{p}': missing {', '.join(missing)}")
    unknown = sorted(set(raw) - set(need))
    if unknown:
        raise TwinInputError(f"PyBaMM pack file '{p}': unknown key {unknown[0]!r}")
    for k in ("cells_in_series", "cells_in_parallel"):
        v = raw[k]
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise TwinInputError(f"PyBaMM pack file '{p}': {k} must be a whole number >= 1, got {v!r}")
    amb = raw["ambient_temperature_c"]
    if isinstance(amb, bool) or not isinstance(amb, (int, float)) or not -60.0 <= float(amb) <= 80.0:
        raise TwinInputError(f"PyBaMM pack file '{p}': ambient_temperature_c must be a number in -60..80, got {amb!r}")
    model = check_model(str(raw["model"]))
    if raw["thermal"] not in THERMAL:
        raise TwinInputError(f"PyBaMM pack file '{p}': thermal must be one of {', '.join(THERMAL)}, "
                             f"got {raw['thermal']!r}")
    if not isinstance(raw["parameter_set"], str) or not raw["parameter_set"]:
        raise TwinInputError(f"PyBaMM pack file '{p}': parameter_set must be a name, got {raw['parameter_set']!r}")
    soc = raw["initial_soc"]
    if soc == "run":
        soc = None
    else:
        soc = check_soc(soc, f"PyBaMM pack file '{p}': initial_soc")
    return CellPack(parameter_set=raw["parameter_set"], model=model, cells_in_series=int(raw["cells_in_series"]),
                    cells_in_parallel=int(raw["cells_in_parallel"]), ambient_temperature_c=float(amb),
                    thermal=str(raw["thermal"]), initial_soc=soc, source=str(p))


def check_soc(value: Any, what: str) -> float:
    """A state of charge in (0, 1].

    Raises:
        TwinInputError: anything else (the message starts with `what`).
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 < float(value) <= 1.0:
        raise TwinInputError(f"{what} must be a number in (0, 1] or 'run', got {value!r}")
    return float(value)


def check_model(name: str) -> str:
    """'spme' / 'dfn' (any case) -> 'SPMe' / 'DFN'.

    Raises:
        TwinInputError: another name.
    """
    for m in MODELS:
        if name.lower() == m.lower():
            return m
    raise TwinInputError(f"PyBaMM model must be one of {', '.join(MODELS)}, got {name!r}")


# -------------------------------------------------------------------------------------------------- the profile


@dataclass(frozen=True)
class Profile:
    """A per-cell current profile for PyBaMM and the figures it carries.

    Attributes:
        time_s: (m,) times from 0 s, increasing.
        current_a: (m,) current per cell [A], positive = discharge.
        bin_s: length of the steps (bins) the points stand for [s].
        duration_s: the run's length [s] (the last time).
        meta: the metadata lines (key -> value), written as ``# key: value``.
    """

    time_s: np.ndarray
    current_a: np.ndarray
    bin_s: float
    duration_s: float
    meta: dict[str, Any] = field(default_factory=dict)

    def charge_ah(self) -> float:
        """Net charge per cell [Ah] as PyBaMM integrates the profile (linear between the points)."""
        return float(np.trapezoid(self.current_a, self.time_s)) * AS_TO_AH


def run_series(series: Any) -> dict[str, np.ndarray]:
    """The columns a profile needs from a run's time series (a RunResult's `series` or timeseries.csv).

    Raises:
        TwinInputError: a column is missing, not finite, or the steps do not follow each other.
    """
    out = {}
    for k in ("time_s", "dt_s", "battery_current_a", "battery_voltage_v", "battery_soc", "battery_loss_w",
              "battery_terminal_power_w", "battery_internal_power_w"):
        if k not in series:
            raise TwinInputError(f"the run's time series has no '{k}' column (not a run of this twin)")
        a = np.asarray(series[k], dtype=float)
        if a.size == 0 or not np.all(np.isfinite(a)):
            raise TwinInputError(f"the run's time series: '{k}' is empty or holds non-finite numbers")
        out[k] = a
    t, dt = out["time_s"], out["dt_s"]
    if np.any(dt <= 0.0) or (t.size > 1 and np.any(np.abs(t[1:] - (t[:-1] + dt[:-1])) > 1e-6 * np.maximum(dt[:-1], 1.0))):
        raise TwinInputError("the run's time series: its steps do not follow each other (time_s[k+1] = "
                             "time_s[k] + dt_s[k])")
    return out


def twin_figures(s: dict[str, np.ndarray]) -> dict[str, float]:
    """The twin's own pack figures from its time series: charge [Ah] and energy [Wh] (each step held constant)."""
    dt = s["dt_s"]
    i = s["battery_current_a"]
    wh = AS_TO_AH  # W s -> W h is the same factor as A s -> A h
    return {
        "twin_charge_net_ah": float(np.sum(i * dt)) * AS_TO_AH,
        "twin_charge_discharge_ah": float(np.sum(np.maximum(i, 0.0) * dt)) * AS_TO_AH,
        "twin_charge_regen_ah": float(np.sum(np.minimum(i, 0.0) * dt)) * AS_TO_AH,
        "twin_energy_terminal_wh": float(np.sum(s["battery_terminal_power_w"] * dt)) * wh,
        "twin_energy_cells_wh": float(np.sum(s["battery_internal_power_w"] * dt)) * wh,
        "twin_heat_wh": float(np.sum(s["battery_loss_w"] * dt)) * wh,
    }


def current_profile(series: Any, pack: CellPack, dt_s: float | None = None,
                    meta: dict[str, Any] | None = None) -> Profile:
    """The per-cell current profile of a run (see the module docstring for the points).

    Args:
        series: the run's time series (`run_series` columns).
        pack: the cell layout.
        dt_s: resample to bins of this length [s] (each bin's mean current); None: the run's own steps.
        meta: extra metadata (vehicle, cycle, ...), written first.

    Raises:
        TwinInputError: dt_s <= 0, longer than the run, not dividing the run into whole bins, or a run whose
            steps are not all equal (at its own resolution).
    """
    s = run_series(series)
    t0 = float(s["time_s"][0])
    edges = np.concatenate([s["time_s"] - t0, [float(s["time_s"][-1] + s["dt_s"][-1] - t0)]])
    duration = float(edges[-1])
    i_cell = s["battery_current_a"] / pack.cells_in_parallel
    if dt_s is None:
        dt = s["dt_s"]
        if np.max(np.abs(dt - dt[0])) > _UNIFORM_REL * dt[0]:
            raise TwinInputError(f"the run's steps are not all equal; give {param('dt_s')} to resample it to equal bins")
        width, values = float(dt[0]), i_cell
    else:
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise TwinInputError(f"{param('dt_s')} must be > 0, got {dt_s!r}")
        if dt_s > duration:
            raise TwinInputError(f"{param('dt_s')} {dt_s:g} s is longer than the run ({duration:g} s)")
        n = round(duration / dt_s)
        if abs(n * dt_s - duration) > 1e-6 * max(dt_s, 1.0):
            raise TwinInputError(f"{param('dt_s')} {dt_s:g} s does not divide the run's {duration:g} s into whole bins (the "
                                 "charge would not be kept exactly); pick a divisor, e.g. 1")
        width = duration / n
        # the charge up to each bin edge, from the staircase of the steps (exact at any edge)
        q_edges = np.concatenate([[0.0], np.cumsum(i_cell * s["dt_s"])])
        bin_edges = np.linspace(0.0, duration, n + 1)
        q_bins = np.interp(bin_edges, edges, q_edges)
        values = np.diff(q_bins) / width
    centres = (np.arange(values.size) + 0.5) * width
    time_s = np.concatenate([[0.0], centres, [duration]])
    current = np.concatenate([[values[0]], values, [values[-1]]])
    figures = twin_figures(s)
    info: dict[str, Any] = dict(meta or {})
    info.update({
        "cells_in_series": pack.cells_in_series,
        "cells_in_parallel": pack.cells_in_parallel,
        "parameter_set": pack.parameter_set,
        "initial_soc": float(s["battery_soc"][0]),
        "ambient_temperature_c": pack.ambient_temperature_c,
        "bin_s": width,
        "duration_s": duration,
        **figures,
        "sign": "positive current = discharge",
        "current": "per cell = pack current / cells_in_parallel",
    })
    return Profile(time_s=time_s, current_a=current, bin_s=width, duration_s=duration, meta=info)


def profile_text(profile: Profile) -> str:
    """The CSV: ``# key: value`` lines, the header ``Time [s],Current [A]``, one row per point."""
    lines = [f"# {k}: {v!r}" if isinstance(v, float) else f"# {k}: {v}" for k, v in profile.meta.items()]
    lines.append("Time [s],Current [A]")
    lines.extend(f"{t!r},{i!r}" for t, i in zip(profile.time_s.tolist(), profile.current_a.tolist(), strict=True))
    return "\n".join(lines) + "\n"


def read_profile(path: str | Path) -> tuple[np.ndarray, np.ndarray, dict[str, str]]:
    """Read a profile CSV written by `profile_text`: (time_s, current_a, metadata as text).

    Raises:
        TwinInputError: not such a file.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise TwinInputError(f"cannot read profile '{p}': {exc}") from None
    meta: dict[str, str] = {}
    rows = []
    header_seen = False
    for n, line in enumerate(text.splitlines(), 1):
        if line.startswith("#"):
            key, _, value = line[1:].partition(":")
            meta[key.strip()] = value.strip()
        elif not header_seen:
            if line.strip() != "Time [s],Current [A]":
                raise TwinInputError(f"profile '{p}' line {n}: expected the header 'Time [s],Current [A]'")
            header_seen = True
        elif line.strip():
            try:
                a, b = line.split(",")
                rows.append((float(a), float(b)))
            except ValueError:
                raise TwinInputError(f"profile '{p}' line {n}: expected two numbers") from None
    if len(rows) < 2:
        raise TwinInputError(f"profile '{p}' has fewer than two points")
    arr = np.asarray(rows)
    return arr[:, 0], arr[:, 1], meta


# -------------------------------------------------------------------------------------------------- PyBaMM


@dataclass(frozen=True)
class CellResult:
    """A PyBaMM run of a profile, beside the twin.

    Attributes:
        series: per output time: time_s, current_a, voltage_v, soc, heat_w, temperature_c (PyBaMM, per cell).
        figures: the comparison figures (charge, energy, heat, time taken).
    """

    series: dict[str, np.ndarray]
    figures: dict[str, Any]


def pybamm_version() -> str | None:
    """The installed PyBaMM's version, or None when the extra is not installed."""
    try:
        from importlib.metadata import version

        return version("pybamm")
    except Exception:  # noqa: BLE001 - not installed
        return None


def run_cell_model(profile: Profile, pack: CellPack, model: str | None = None,
                   parameter_set: str | None = None, initial_soc: float | None = None) -> CellResult:
    """Run the profile through a PyBaMM model and compare it with the twin's figures in `profile.meta`.

    Args:
        profile: the per-cell current profile.
        pack: the layout (and the default model and parameter set).
        model: "SPMe" or "DFN" (default: the pack file's).
        parameter_set: PyBaMM parameter set (default: the pack file's).
        initial_soc: the cell's SOC at the start (default: the pack file's; there 'run' = the run's own).

    Returns:
        The cell's series and the figures: PyBaMM's charge throughput × cells in parallel against the twin's
        (relative difference), the pack energy at the terminals (cell energy × cells) against the twin's,
        the heat, the cell voltage range against the parameter set's limits, and the time PyBaMM took (wall
        and CPU: building, discretising and solving the model).

    Raises:
        TwinInputError: PyBaMM is not installed, the model or parameter set is unknown, or the solve failed
            (one line with PyBaMM's reason, e.g. a voltage cut-off reached).
    """
    if pybamm_version() is None:
        raise TwinInputError("PyBaMM is not installed: pip install -e '.[battery]' (the optional extra)")
    import pybamm

    name = check_model(model or pack.model)
    pset = parameter_set or pack.parameter_set
    try:
        values = pybamm.ParameterValues(pset)
    except Exception as exc:  # noqa: BLE001 - unknown set: PyBaMM raises several kinds
        raise TwinInputError(f"PyBaMM parameter set {pset!r}: {_first_line(exc)}") from None
    t, i = np.asarray(profile.time_s, dtype=float), np.asarray(profile.current_a, dtype=float)
    amb_k = pack.ambient_temperature_c + ZERO_C_IN_K
    values.update({"Current function [A]": pybamm.Interpolant(t, i, pybamm.t, interpolator="linear"),
                   "Ambient temperature [K]": amb_k, "Initial temperature [K]": amb_k})
    cls = {"SPMe": pybamm.lithium_ion.SPMe, "DFN": pybamm.lithium_ion.DFN}[name]
    # "heat of mixing" is PyBaMM's default since 26.x; named so that the choice is visible (and PyBaMM quiet)
    cell_model = cls(options={"thermal": pack.thermal, "heat of mixing": "true"})
    if initial_soc is not None:
        soc0 = check_soc(initial_soc, "initial SOC")
    elif pack.initial_soc is not None:
        soc0 = pack.initial_soc
    else:
        soc0 = float(profile.meta.get("initial_soc", 1.0))
    v_lo = float(values["Lower voltage cut-off [V]"])
    v_hi = float(values["Upper voltage cut-off [V]"])
    cap_ah = float(values["Nominal cell capacity [A.h]"])
    t_start, cpu_start = time.perf_counter(), time.process_time()
    try:
        # atol 1e-9 (PyBaMM's default 1e-6): the solver's own charge state (discharge capacity, in A h) then
        # stays within ~1e-6 of the charge its current passes; with 1e-6 it drifts by ~5e-4 over a WLTC-1
        solver = pybamm.IDAKLUSolver(rtol=SOLVER_RTOL, atol=SOLVER_ATOL)
        sim = pybamm.Simulation(cell_model, parameter_values=values, solver=solver)
        sol = sim.solve(t_eval=t, initial_soc=soc0)  # every point a stop: the solver steps on no kink of the current
    except Exception as exc:  # noqa: BLE001 - solver and model errors of many kinds
        raise TwinInputError(f"PyBaMM ({name}, {pset}) failed: {_first_line(exc)}") from None
    took_s, cpu_s = time.perf_counter() - t_start, time.process_time() - cpu_start
    ts = np.asarray(sol["Time [s]"].entries, dtype=float)
    if ts[-1] < float(t[-1]) * (1.0 - 1e-9):
        reason = getattr(sol, "termination", "?")
        raise TwinInputError(f"PyBaMM ({name}, {pset}) stopped at {ts[-1]:.1f} s of {t[-1]:.1f} s: {reason}")
    volt = np.asarray(sol["Voltage [V]"].entries, dtype=float)
    cur = np.asarray(sol["Current [A]"].entries, dtype=float)
    q_dis = np.asarray(sol["Discharge capacity [A.h]"].entries, dtype=float)
    heat = np.asarray(sol["Total heating [W]"].entries, dtype=float)
    temp = np.asarray(sol["Volume-averaged cell temperature [K]"].entries, dtype=float) - ZERO_C_IN_K
    e_cell_wh = float(np.trapezoid(volt * cur, ts)) * AS_TO_AH
    n_p, n_s = pack.cells_in_parallel, pack.cells_in_series
    m = profile.meta
    q_twin = float(m["twin_charge_net_ah"])
    q_pack = float(q_dis[-1] - q_dis[0]) * n_p  # the cell's own charge state, as PyBaMM integrated it
    e_pack = e_cell_wh * n_p * n_s
    e_twin = float(m["twin_energy_terminal_wh"])
    heat_pack_wh = float(np.trapezoid(heat, ts)) * AS_TO_AH * n_p * n_s
    figures = {
        "pybamm_version": pybamm_version(),
        "model": name,
        "parameter_set": pset,
        "cells_in_series": n_s,
        "cells_in_parallel": n_p,
        "pybamm_time_s": took_s,
        "pybamm_cpu_s": cpu_s,
        "initial_soc": {"twin": float(profile.meta.get("initial_soc", float("nan"))), "cell": soc0},
        "charge_pack_ah": {"twin": q_twin, "pybamm": q_pack, "rel_difference": _rel(q_pack, q_twin)},
        "energy_pack_terminal_wh": {"twin": e_twin, "pybamm": e_pack, "rel_difference": _rel(e_pack, e_twin)},
        "heat_pack_wh": {"twin": float(m["twin_heat_wh"]), "pybamm": heat_pack_wh},
        "cell_voltage_v": {"min": float(volt.min()), "max": float(volt.max()), "limits": [v_lo, v_hi]},
        "cell_temperature_c": {"start": float(temp[0]), "max": float(temp.max()), "end": float(temp[-1])},
    }
    soc = soc0 - (q_dis - q_dis[0]) / cap_ah
    return CellResult(series={"time_s": ts, "current_a": cur, "voltage_v": volt, "soc": soc, "heat_w": heat,
                              "temperature_c": temp}, figures=figures)


def _rel(a: float, b: float) -> float:
    return (a - b) / b if b != 0.0 else float("nan")


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0].strip() if text else type(exc).__name__


def comparison_table(cell: CellResult, twin_series: dict[str, np.ndarray], pack: CellPack) -> dict[str, np.ndarray]:
    """Cell and twin side by side at PyBaMM's output times (the twin per cell: pack voltage ÷ cells in series,
    pack heat ÷ cells, the pack's SOC)."""
    s = twin_series
    t0 = float(s["time_s"][0])
    mids = s["time_s"] - t0 + 0.5 * s["dt_s"]
    t = cell.series["time_s"]

    def at(x: np.ndarray) -> np.ndarray:
        return np.interp(t, mids, x)

    return {
        "time_s": t,
        "current_a": cell.series["current_a"],
        "voltage_pybamm_v": cell.series["voltage_v"],
        "voltage_twin_v": at(s["battery_voltage_v"]) / pack.cells_in_series,
        "soc_pybamm": cell.series["soc"],
        "soc_twin": at(s["battery_soc"]),
        "heat_pybamm_w": cell.series["heat_w"],
        "heat_twin_w": at(s["battery_loss_w"]) / pack.n_cells,
        "temperature_pybamm_c": cell.series["temperature_c"],
    }


# -------------------------------------------------------------------------------------------------- run folders


def read_run(folder: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any], Path]:
    """The time series, summary and the folder of a saved run (`twin run ... --out DIR`; with `--model both`,
    its forward/ run).

    Raises:
        TwinInputError: not a run folder, or a time series this twin did not write.
    """
    import pandas as pd

    from twin.io import read_summary

    d = Path(folder)
    if not d.is_dir():
        raise TwinInputError(f"run folder '{d}' does not exist")
    if not (d / "timeseries.csv").is_file() and (d / "forward" / "timeseries.csv").is_file():
        d = d / "forward"  # `twin run --model both --out DIR` puts each model in its own folder
    ts = d / "timeseries.csv"
    if not ts.is_file():
        raise TwinInputError(f"'{d}' is not a run folder (no timeseries.csv); save one with `twin run SCENE "
                             f"{param('cycle')} NAME {param('out')} DIR`")
    try:
        frame = pd.read_csv(ts, comment="#")
    except Exception as exc:  # noqa: BLE001 - pandas parser errors of several kinds
        raise TwinInputError(f"'{ts}' is not a readable time series ({_first_line(exc)})") from None
    return run_series({k: frame[k].to_numpy() for k in frame.columns}), read_summary(d), d


def export_run(folder: str | Path, pack: CellPack, dt_s: float | None = None) -> tuple[Profile, dict[str, np.ndarray]]:
    """The profile of a saved run folder (vehicle, cycle and final ratio in its metadata) and its time series."""
    series, summary, d = read_run(folder)
    meta: dict[str, Any] = {"source": "twin export pybamm", "run": str(d)}
    try:
        from twin.io import load_run_params

        meta["vehicle"] = load_run_params(d).name
    except TwinInputError:
        meta["vehicle"] = "?"
    meta.update({"model": summary.get("model", "?"), "cycle": summary.get("cycle", "?"),
                 "final_ratio": summary.get("final_ratio", "?")})
    return current_profile(series, pack, dt_s, meta), series
