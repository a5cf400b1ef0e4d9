"""Measured-run files made by the twin itself, with measurement effects: for the shipped example and for the
tests that check `twin validate`, `twin coastdown` and the reader against a known truth.

The effects are those of a real DAQ: a sample rate below the model's, Gaussian sensor noise per channel,
an optional current offset and an optional dropout (empty cells) in one channel. Deterministic for a seed.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from twin.units import MPS_TO_KPH

DEFAULT_NOISE = {"speed_kmh": 0.05, "battery_voltage_v": 0.2, "battery_current_a": 0.5, "wheel_power_w": 50.0,
                 "soc": 0.0}
"""Standard deviations of the sensor noise, per column."""


def measured_frame(result: Any, rate_hz: float = 10.0, noise: dict[str, float] | None = None, seed: int = 0,
                   current_offset_a: float = 0.0, dropout: tuple[str, float, float] | None = None,
                   with_gear: bool = True):  # noqa: ANN201 - pandas DataFrame
    """A model result sampled at `rate_hz` as a measured-run table (columns named as `twin.lab.measured` reads).

    Args:
        result: a `RunResult` (forward or backward); its step values are sampled at the DAQ times.
        rate_hz: DAQ rate; the samples are the model's values at each DAQ time (held over a model step).
        noise: standard deviation per column (default `DEFAULT_NOISE`); 0 for none.
        seed: random seed of the noise.
        current_offset_a: a constant offset added to the logged current (a zero error of the sensor).
        dropout: (column, start_s, duration_s): that column is left empty over the stretch.
        with_gear: include the gear column.
    """
    import pandas as pd

    s = result.series
    noise = dict(DEFAULT_NOISE if noise is None else noise)
    rng = np.random.default_rng(seed)
    mt = np.asarray(s["time_s"], dtype=float)
    dt = np.asarray(s["dt_s"], dtype=float) if "dt_s" in s else np.full(mt.shape, float(np.median(np.diff(mt))))
    t_end = float(mt[-1] + dt[-1])
    n = int(np.floor((t_end - mt[0]) * rate_hz + 1e-9))
    t = mt[0] + np.arange(n) / rate_hz
    k = np.clip(np.searchsorted(mt, t + 1e-9, side="right") - 1, 0, len(mt) - 1)
    cols = {
        "time_s": t,
        "speed_kmh": np.asarray(s["speed_mps"])[k] * MPS_TO_KPH,
        "battery_voltage_v": np.asarray(s["battery_voltage_v"])[k],
        "battery_current_a": np.asarray(s["battery_current_a"])[k] + current_offset_a,
        "wheel_power_w": np.asarray(s["wheel_power_w"])[k],
        "soc": np.asarray(s["battery_soc"])[k],
    }
    if with_gear:
        cols["gear"] = np.asarray(s["gear"])[k].astype(int)
    for name, sigma in noise.items():
        if sigma and name in cols:
            cols[name] = cols[name] + rng.normal(0.0, sigma, size=n)
    cols["speed_kmh"] = np.maximum(cols["speed_kmh"], 0.0)
    cols["soc"] = np.clip(cols["soc"], 0.0, 1.0)
    df = pd.DataFrame(cols)
    if dropout is not None:
        col, t0, length = dropout
        df.loc[(t >= t0) & (t < t0 + length), col] = np.nan
    return df


def write_measured_csv(df: Any, path: str | os.PathLike[str], header_comment: str = "") -> None:
    """Write a measured-run table as CSV (atomically; dropouts as empty cells)."""
    from twin.io import write_text

    fmt = {"time_s": "%.3f", "speed_kmh": "%.3f", "battery_voltage_v": "%.3f", "battery_current_a": "%.3f",
           "wheel_power_w": "%.1f", "soc": "%.6f"}
    lines = [f"# {line}" for line in header_comment.splitlines()] if header_comment else []
    lines.append(",".join(df.columns))
    arrays = [df[c].to_numpy() for c in df.columns]
    for row in zip(*arrays):
        cells = []
        for c, x in zip(df.columns, row):
            if isinstance(x, float) and np.isnan(x):
                cells.append("")
            elif c in fmt:
                cells.append(fmt[c] % x)
            else:
                cells.append(str(int(x)) if float(x).is_integer() else repr(float(x)))
        lines.append(",".join(cells))
    write_text(path, "\n".join(lines) + "\n")


def coastdown_frame(time_s: np.ndarray, speed_mps: np.ndarray, rate_hz: float = 10.0, noise_kmh: float = 0.05,
                    seed: int = 0):  # noqa: ANN201 - pandas DataFrame
    """A coast-down speed trace sampled at `rate_hz` (linear interpolation) with speed-sensor noise."""
    import pandas as pd

    rng = np.random.default_rng(seed)
    t = np.arange(time_s[0], time_s[-1] + 1e-9, 1.0 / rate_hz)
    v = np.interp(t, time_s, speed_mps) * MPS_TO_KPH + rng.normal(0.0, noise_kmh, size=t.size)
    return pd.DataFrame({"time_s": t - t[0], "speed_kmh": np.maximum(v, 0.0)})
