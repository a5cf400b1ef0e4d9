"""The data panels of `twin view`: Dear ImGui windows with ImPlot plots, drawn by a MuJoCo Studio viewer
plugin (`mujoco.studio.plugin.ViewerPlugin`, hosted GUIs submitted on every `BuildGuiEvent`).

Panels: *replay* (time slider, play/pause, play speed, jump to the first second the van cannot follow, the
figures at the cursor), *speed* (the trace, its tolerance band and the roller speed, with the cursor),
*battery* (internal power and SOC against time) and *motor* (the operating point and a short trail on the
efficiency map: iso-efficiency lines, the drive and regeneration envelopes).

The plots show a window of cycle time around the cursor and are fed decimated arrays (at most
`_PLOT_POINTS` points per line), so that a frame stays cheap whatever the length of the run.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from twin.units import RAD_S_TO_RPM
from twin.view.replay import PLAY_SPEEDS, Replay, ReplayClock

_PLOT_POINTS = 1500
_WINDOW_S = 120.0  # cycle time shown around the cursor by the time plots
_TRAIL_S = 8.0  # cycle time of the operating-point trail on the motor map
_EFFICIENCY_LEVELS = (0.5, 0.7, 0.8, 0.85, 0.88, 0.9)

PANEL_NAMES: tuple[str, ...] = ("replay", "speed", "battery", "motor")
"""The hosted GUIs the plugin submits (their ImGui ids are ``twin_<name>``)."""


def _decimate(t: np.ndarray, *ys: np.ndarray, lo: float, hi: float, n: int = _PLOT_POINTS) -> list[np.ndarray]:
    """The samples of t (and ys) inside [lo, hi], thinned to at most n points."""
    i0 = max(int(np.searchsorted(t, lo, side="left")) - 1, 0)
    i1 = min(int(np.searchsorted(t, hi, side="right")) + 1, t.size)
    step = max(1, (i1 - i0) // n)
    return [a[i0:i1:step] for a in (t, *ys)]


def efficiency_contours(components: Any, levels: tuple[float, ...] = _EFFICIENCY_LEVELS,
                        n_grid: int = 161) -> dict[str, Any]:
    """Iso-efficiency lines of the motor map inside its envelope, and the envelope, in rpm and N m.

    Args:
        components: `twin.components.Components` of the run's parameters (motor map and torque limits).
        levels: efficiencies to draw.
        n_grid: grid points per axis.

    Returns:
        {"levels": [(level, x_rpm, y_nm) segments as pairs for ImPlot's Segments flag], "speed_rpm",
        "drive_nm", "regen_nm" (negative), "limits": (x0, x1, y0, y1)}.
    """
    import contourpy  # matplotlib's own contour generator

    motor, motor_map = components.params.motor, components.motor_map
    w_max = motor.max_speed_rad_s * 1.04
    t_hi = 1.08 * max(motor.peak_torque_nm, 1.0)
    t_lo = -1.08 * max(motor.regen_peak_torque_nm, 0.0) if motor.regen_peak_torque_nm > 0 else -0.1 * t_hi
    ws = np.linspace(0.0, w_max, n_grid)
    ts = np.linspace(t_lo, t_hi, n_grid)
    s, t = np.meshgrid(ws, ts)
    with np.errstate(invalid="ignore", divide="ignore"):
        eta = np.asarray(motor_map.efficiency(s, t), dtype=float)
    drive = np.asarray(components.drive_torque_limit_nm(ws), dtype=float)
    regen = np.asarray(components.regen_torque_limit_nm(ws), dtype=float)
    inside = (t <= drive[None, :]) & (t >= -regen[None, :])
    eta = np.where(inside & np.isfinite(eta), eta, np.nan)
    gen = contourpy.contour_generator(ws * RAD_S_TO_RPM, ts, eta, line_type=contourpy.LineType.Separate)
    out = []
    for lev in levels:
        xs, ys = [], []
        for line in gen.lines(lev):
            if len(line) < 2:
                continue
            a = np.repeat(line, 2, axis=0)[1:-1]  # p0 p1 p1 p2 p2 ... : consecutive pairs are segments
            xs.append(a[:, 0])
            ys.append(a[:, 1])
        if xs:
            out.append((lev, np.concatenate(xs), np.concatenate(ys)))
    return {"levels": out, "speed_rpm": ws * RAD_S_TO_RPM, "drive_nm": drive, "regen_nm": -regen,
            "limits": (0.0, w_max * RAD_S_TO_RPM, t_lo, t_hi)}


def make_panel_plugin(replay: Replay, clock: ReplayClock, motor_map: dict[str, Any] | None, title: str):  # noqa: ANN201
    """The Studio viewer plugin that draws the panels (imports MuJoCo Studio; call in the viewing process)."""
    from mujoco.studio import messages, plugin
    from mujoco.studio.dear_imgui import dear_imgui as imgui
    from mujoco.studio.implot import implot

    vec2, vec4 = imgui.Vec2, imgui.Vec4
    cursor_col = vec4(1.0, 0.84, 0.24, 1.0)
    bad_col = vec4(1.0, 0.3, 0.3, 1.0)
    speed_labels = [f"{s:g}x" for s in PLAY_SPEEDS]
    t_all = replay.time_s
    power_kw = replay.battery_power_w / 1000.0
    soc_pct = replay.soc * 100.0
    motor_rpm = replay.motor_speed_rad_s * RAD_S_TO_RPM

    def _line(label: str, xs: np.ndarray, ys: np.ndarray, flags: int = 0) -> None:
        # this ImPlot takes the item colours from its colormap (no per-item style in the Python binding)
        implot.PlotLine(label, xs, ys, flags)

    class TwinPanels(plugin.ViewerPlugin):
        """Panels of one replayed forward run."""

        def __init__(self) -> None:
            self.frames = 0  # GUI frames built (the test reads it to know the panels were drawn)

        def _on_build_gui(self, event) -> None:  # noqa: ANN001 - annotated below
            del event
            self.submit_hosted_gui("Replay###twin_replay", self._replay, shape_hint=plugin.GuiShapeHint.WIDE,
                                   description="time, play, speed, the figures at the cursor")
            self.submit_hosted_gui("Speed###twin_speed", self._speed, shape_hint=plugin.GuiShapeHint.WIDE,
                                   description="roller speed against the trace and its tolerance band")
            self.submit_hosted_gui("Battery###twin_battery", self._battery, shape_hint=plugin.GuiShapeHint.WIDE,
                                   description="battery internal power and SOC")
            if motor_map is not None:
                self.submit_hosted_gui("Motor###twin_motor", self._motor, shape_hint=plugin.GuiShapeHint.SQUARE,
                                       description="motor operating point on its efficiency map")
            self.frames += 1

        # Studio finds handlers by the type annotation of their argument; this module's postponed annotations
        # name a class local to make_panel_plugin, so the annotation is set to the class itself.
        _on_build_gui.__annotations__["event"] = messages.BuildGuiEvent
        _on_build_gui = messages.handler(_on_build_gui)

        # -- replay controls and the figures at the cursor
        def _replay(self) -> None:
            s = replay.sample(clock.time_s)
            imgui.Text(title)
            if imgui.Button("Pause" if clock.playing else "Play"):
                clock.toggle()
            imgui.SameLine()
            try:
                k = PLAY_SPEEDS.index(clock.speed)
            except ValueError:
                k = PLAY_SPEEDS.index(1.0)
            imgui.SetNextItemWidth(90.0)
            changed, k = imgui.Combo("speed", k, speed_labels)
            if changed:
                clock.set_speed(PLAY_SPEEDS[k])
            imgui.SameLine()
            if replay.first_behind_s is not None:
                if imgui.Button(f"first second behind ({replay.first_behind_s:.0f} s)"):
                    clock.seek(replay.first_behind_s)
            else:
                imgui.TextDisabled("the van follows the whole trace")
            imgui.SetNextItemWidth(-1.0)
            changed, t_new = imgui.SliderFloat("##time", clock.time_s, replay.start_s, replay.end_s, "%.1f s")
            if changed:
                clock.seek(t_new)
            off = s.speed_kmh < s.band_lo_kmh or s.speed_kmh > s.band_hi_kmh
            imgui.Text(f"t {s.time_s:7.1f} s  {s.phase}")
            imgui.SameLine()
            txt = f"speed {s.speed_kmh:6.1f} km/h (trace {s.speed_ref_kmh:6.1f})"
            if off:
                imgui.TextColored(bad_col, txt + "  outside the band")
            else:
                imgui.Text(txt)
            gear = "N" if s.gear == 0 else str(s.gear)
            imgui.Text(f"gear {gear}   SOC {100.0 * s.soc:6.2f} %   battery {s.battery_power_w / 1000.0:6.2f} kW   "
                       f"motor {s.motor_speed_rad_s * RAD_S_TO_RPM:5.0f} rpm {s.motor_torque_nm:6.1f} N m")

        def _time_window(self) -> tuple[float, float]:
            t = clock.time_s
            lo = max(replay.start_s, t - 0.75 * _WINDOW_S)
            return lo, lo + _WINDOW_S

        # -- speed against the trace
        def _speed(self) -> None:
            lo, hi = self._time_window()
            t, ref, v, blo, bhi = _decimate(t_all, replay.speed_ref_kmh, replay.speed_kmh, replay.band_lo_kmh,
                                            replay.band_hi_kmh, lo=lo, hi=hi)
            if implot.BeginPlot("##speed", vec2(-1.0, -1.0)):
                implot.SetupAxes("cycle time [s]", "speed [km/h]")
                implot.SetupAxisLimits(implot.Axis.X1, lo, hi, implot.Cond.Always)
                top = max(float(np.max(bhi)) if bhi.size else 0.0, 10.0) * 1.08
                implot.SetupAxisLimits(implot.Axis.Y1, 0.0, top, implot.Cond.Always)
                implot.PlotShaded(f"±{replay.band_kmh:g} km/h band", t, blo, bhi)
                _line("trace", t, ref)
                _line("roller", t, v)
                self._cursor()
                implot.EndPlot()

        def _cursor(self) -> None:
            changed, x, *_ = implot.DragLineX(0, clock.time_s, cursor_col, 2.0)
            if changed:
                clock.seek(x)

        # -- battery power and SOC
        def _battery(self) -> None:
            lo, hi = self._time_window()
            t, p, soc = _decimate(t_all, power_kw, soc_pct, lo=lo, hi=hi)
            if implot.BeginPlot("##battery", vec2(-1.0, -1.0)):
                implot.SetupAxes("cycle time [s]", "battery power [kW]")
                implot.SetupAxis(implot.Axis.Y2, "SOC [%]", implot.AxisFlags.AuxDefault)
                implot.SetupAxisLimits(implot.Axis.X1, lo, hi, implot.Cond.Always)
                p_lo = min(float(np.min(p)) if p.size else 0.0, -1.0)
                p_hi = max(float(np.max(p)) if p.size else 0.0, 1.0)
                implot.SetupAxisLimits(implot.Axis.Y1, 1.1 * p_lo, 1.1 * p_hi, implot.Cond.Always)
                s_lo, s_hi = (float(np.min(soc)), float(np.max(soc))) if soc.size else (0.0, 100.0)
                pad = max(0.05 * (s_hi - s_lo), 0.05)
                implot.SetupAxisLimits(implot.Axis.Y2, s_lo - pad, s_hi + pad, implot.Cond.Always)
                implot.SetAxes(implot.Axis.X1, implot.Axis.Y1)
                _line("power", t, p)
                implot.SetAxes(implot.Axis.X1, implot.Axis.Y2)
                _line("SOC", t, soc)
                implot.SetAxes(implot.Axis.X1, implot.Axis.Y1)
                self._cursor()
                implot.EndPlot()

        # -- the motor's operating point on its efficiency map
        def _motor(self) -> None:
            assert motor_map is not None
            x0, x1, y0, y1 = motor_map["limits"]
            if implot.BeginPlot("##motor", vec2(-1.0, -1.0)):
                implot.SetupAxes("motor speed [rpm]", "torque [N m]")
                implot.SetupAxesLimits(x0, x1, y0, y1, implot.Cond.Always)
                implot.SetupLegend(int(implot.Location.South),  # below the map, not over it
                                   int(implot.LegendFlags.Outside) | int(implot.LegendFlags.Horizontal))
                for lev, xs, ys in motor_map["levels"]:
                    _line(f"{100 * lev:.0f} %", xs, ys, int(implot.LineFlags.Segments))
                _line("envelope", motor_map["speed_rpm"], motor_map["drive_nm"])
                _line("##regen envelope", motor_map["speed_rpm"], motor_map["regen_nm"])
                t = clock.time_s
                i0 = replay.index(t - _TRAIL_S)
                i1 = replay.index(t) + 1
                step = max(1, (i1 - i0) // 80)
                _line("trail", motor_rpm[i0:i1:step], replay.motor_torque_nm[i0:i1:step])
                i = i1 - 1
                implot.PlotScatter("operating point", motor_rpm[i:i + 1], replay.motor_torque_nm[i:i + 1])
                implot.EndPlot()

    return TwinPanels()


def finite_or_none(x: Any) -> float | None:
    """x as a float, or None when it is missing or not finite (summary figures use null / NaN for 'none')."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None
