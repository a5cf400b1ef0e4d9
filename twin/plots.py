"""Figures from run results (matplotlib object API, Agg backend; no simulation, no files: `twin.io.save_figure`
writes them)."""

from __future__ import annotations

from typing import Any

import numpy as np

from twin.units import MPS_TO_KPH


def _figure(nrows: int = 1, height: float = 3.2):  # noqa: ANN202
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, height * nrows), layout="constrained")
    axes = [fig.add_subplot(nrows, 1, k + 1) for k in range(nrows)]
    return fig, axes


def label(name: str, unit: str) -> str:
    """Axis label in the 'Name [unit]' form."""
    return f"{name} [{unit}]"


def _shade(ax: Any, t: np.ndarray, mask: np.ndarray, text: str) -> None:
    if mask is None or not np.any(mask):
        return
    m = np.asarray(mask, dtype=bool)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], m.astype(int), [0]])))
    for k, (a, b) in enumerate(zip(edges[::2], edges[1::2])):
        ax.axvspan(t[a], t[min(b, len(t) - 1)], color="tab:red", alpha=0.15, lw=0, label=text if k == 0 else None)


def speed_figure(series: dict[str, np.ndarray], title: str = ""):  # noqa: ANN201
    """Reference and achieved speed, with the seconds the van could not follow shaded."""
    fig, (ax,) = _figure()
    t = series["time_s"]
    ref = series.get("speed_ref_mps", series["speed_mps"]) * MPS_TO_KPH
    ax.plot(t, ref, color="0.4", lw=1.0, label="reference")
    if "speed_ref_mps" in series:
        ax.plot(t, series["speed_mps"] * MPS_TO_KPH, color="tab:blue", lw=1.0, label="achieved")
    _shade(ax, t, series.get("infeasible"), "cannot follow")
    ax.set_xlabel(label("Time", "s"))
    ax.set_ylabel(label("Speed", "km/h"))
    ax.set_title(title)
    ax.legend(loc="upper left")
    ax.grid(alpha=0.3)
    return fig


def power_figure(series: dict[str, np.ndarray], title: str = ""):  # noqa: ANN201
    """Wheel, motor electrical and battery powers."""
    fig, (ax,) = _figure()
    t = series["time_s"]
    for key, name, color in (("wheel_power_w", "wheel", "tab:green"),
                             ("motor_power_elec_w", "motor (electrical)", "tab:orange"),
                             ("battery_internal_power_w", "battery", "tab:blue")):
        if key in series:
            ax.plot(t, series[key] / 1000.0, lw=0.8, color=color, label=name)
    ax.axhline(0.0, color="0.5", lw=0.5)
    ax.set_xlabel(label("Time", "s"))
    ax.set_ylabel(label("Power", "kW"))
    ax.set_title(title)
    ax.legend(loc="upper left")
    ax.grid(alpha=0.3)
    return fig


def soc_figure(series: dict[str, np.ndarray], title: str = ""):  # noqa: ANN201
    """State of charge and terminal voltage."""
    fig, (ax, ax2) = _figure(2, 2.6)
    t = series["time_s"]
    ax.plot(t, series["battery_soc"] * 100.0, color="tab:purple", lw=1.0)
    ax.set_ylabel(label("SOC", "%"))
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax2.plot(t, series["battery_voltage_v"], color="tab:brown", lw=0.8)
    ax2.set_ylabel(label("Terminal voltage", "V"))
    ax2.set_xlabel(label("Time", "s"))
    ax2.grid(alpha=0.3)
    return fig


def run_figures() -> tuple[tuple[str, Any], ...]:
    """The figures of a run folder (`twin.io.write_run_dir(..., figures=run_figures())`): file name, maker."""
    return (("speed.png", speed_figure), ("power.png", power_figure), ("soc.png", soc_figure))
