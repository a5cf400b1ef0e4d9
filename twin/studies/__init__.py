"""Studies built on the models: final-ratio sweep, road grades, constant speed, top speed, range, report.

The model is a parameter of every study: `twin.runs.run_model` (re-exported here) runs the backward
(quasi-static) model or the forward (MuJoCo) model on one cycle, so each study is written once for both. Helpers shared
by the studies live here too: ratio lists, statistics, CSV text and matplotlib figures (imported
lazily, so importing the studies costs no matplotlib).

Modules: `sweep` (Fig. 7), `grades` (Sec. 7.1-7.2, Fig. 11-12), `steady` (Fig. 13, 15), `topspeed`
(Fig. 8, eq. 8), `range_test` (SAE J1634 single-cycle test), `report` (one HTML page of all), `maps` (the
shipped motor maps by name, and the saving of 3.54 over 4.3 as a band across them).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from twin.errors import TwinInputError, param
from twin.limits import MAX_RATIOS
from twin.runs import DEFAULT_SCENE, MODELS, check_model, run_model

__all__ = [
    "DEFAULT_SCENE",
    "MODELS",
    "check_model",
    "describe",
    "new_figure",
    "parse_ratios",
    "run_model",
    "rows_to_csv",
]

_RATIO_DECIMALS = 12  # grid values are rounded so that 3.0 + 7 * 0.05 prints as 3.35


def _parse_float(text: str, what: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise TwinInputError(f"{what}: {text.strip()!r} is not a number") from None
    if not math.isfinite(x):
        raise TwinInputError(f"{what}: {text.strip()!r} is not a finite number")
    return x


def parse_ratios(spec: str, what: str = param("final_ratios")) -> list[float]:
    """Final ratios from `start:stop:step` or a comma list.

    The range is start, start + step, ... up to and including stop, within step/2 (that is, the
    last value is start + K step with K = floor((stop - start)/step + 1/2)); values are rounded to
    12 decimals. A comma list keeps its order (the first ratio is the baseline where one is needed).

    Raises:
        TwinInputError: empty text, a non-number, a ratio <= 0, a step <= 0, a reversed range, or a
            ratio given twice.
    """
    text = str(spec).strip()
    if not text:
        raise TwinInputError(f"{what}: no final ratio given (use START:STOP:STEP or a comma list)")
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise TwinInputError(f"{what}: a range is START:STOP:STEP, got {text!r}")
        start, stop, step = (_parse_float(s, what) for s in parts)
        if step <= 0.0:
            raise TwinInputError(f"{what}: the step of {text!r} must be > 0")
        if stop < start:
            raise TwinInputError(f"{what}: the range {text!r} is reversed (stop {stop:g} < start {start:g})")
        k = math.floor((stop - start) / step + 0.5)  # counted before the list is made: 3:5:1e-12 is refused
        if k + 1 > MAX_RATIOS:
            raise TwinInputError(f"{what}: {text!r} makes {k + 1:.3g} ratios, more than the limit of {MAX_RATIOS}")
        values = [round(start + j * step, _RATIO_DECIMALS) for j in range(k + 1)]
    else:
        items = [s for s in text.split(",")]
        if any(not s.strip() for s in items):
            raise TwinInputError(f"{what}: empty entry in the list {text!r}")
        if len(items) > MAX_RATIOS:
            raise TwinInputError(f"{what}: {len(items)} ratios, more than the limit of {MAX_RATIOS}")
        values = [_parse_float(s, what) for s in items]
    bad = [v for v in values if v <= 0.0]
    if bad:
        raise TwinInputError(f"{what}: final ratios must be > 0, got {bad[0]:g}")
    if len(set(values)) != len(values):
        dup = next(v for v in values if values.count(v) > 1)
        raise TwinInputError(f"{what}: final ratio {dup:g} is given twice")
    return values


def describe(values: Iterable[float]) -> dict[str, float | int | None]:
    """Mean, sample standard deviation (ddof = 1; 0 for one value), min, max and count of numbers."""
    x = np.asarray(list(values), dtype=float)
    if x.size == 0:
        return {"mean": None, "std": None, "min": None, "max": None, "n": 0}
    return {"mean": float(x.mean()), "std": float(x.std(ddof=1)) if x.size > 1 else 0.0,
            "min": float(x.min()), "max": float(x.max()), "n": int(x.size)}


def rows_to_csv(rows: Sequence[dict[str, Any]], columns: Sequence[str] | None = None) -> str:
    """CSV text of a list of flat dicts (columns in the given order, else the first row's)."""
    cols = list(columns) if columns is not None else (list(rows[0]) if rows else [])
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow(["" if r.get(c) is None else (f"{r[c]:.10g}" if isinstance(r.get(c), float) else r.get(c))
                    for c in cols])
    return buf.getvalue()


def new_figure(nrows: int = 1, ncols: int = 1, width_in: float = 10.0, height_in: float = 3.6):  # noqa: ANN201
    """A matplotlib Figure (Agg, object API) and its axes as a flat list."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in * nrows), layout="constrained")
    axes = [fig.add_subplot(nrows, ncols, k + 1) for k in range(nrows * ncols)]
    return fig, axes
