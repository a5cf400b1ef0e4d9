"""Gear choice on whole traces: what the backward model offers a parsed strategy (`twin.gears`) to choose
with (the trace, the operating points of every gear, the kick-down), and the call to it."""

from __future__ import annotations

from functools import cached_property

import numpy as np

from twin import gears as gearlib
from twin.backward.arrays import Picked, rows_view
from twin.components import Components
from twin.powertrain import SHORTFALL_TOL_NM, feasible_by_gear, powertrain_point


class _Trace:
    """The backward model's `twin.gears.strategy.TraceDemand`: a trace's intervals and its physics."""

    def __init__(self, c: Components, time_s: np.ndarray, dt_s: np.ndarray, v: np.ndarray, a: np.ndarray,
                 wheel_torque_nm: np.ndarray, final_ratio_scale: np.ndarray,
                 previous: tuple[np.ndarray, np.ndarray] | None) -> None:
        self.c = c
        self.time_s, self.dt_s, self.speed_mps, self.accel_mps2 = time_s, dt_s, v, a
        self.wheel_torque_nm, self.final_ratio_scale, self.previous = wheel_torque_nm, final_ratio_scale, previous
        self.shape = wheel_torque_nm.shape
        self.schedule = c.schedule
        self.dwell_s, self.margin_w = c.params.gears.min_dwell_s, c.params.gears.optimal_margin_w

    def rows(self, x: np.ndarray) -> np.ndarray:
        return rows_view(x, self.shape)

    @cached_property
    def moving(self) -> np.ndarray:
        return rows_view(self.speed_mps > 0.0, self.shape)

    def by_gear(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Battery-side (motor electrical) power, feasibility and shortfall power of every gear, (n, k, N)."""
        c, n, shape, v = self.c, self.c.n_gears, self.shape, self.speed_mps
        ratios = c.ratios.reshape((n,) + (1,) * len(shape)) * self.final_ratio_scale[None]
        per = powertrain_point(c, v[None], self.accel_mps2[None], self.wheel_torque_nm[None],
                               np.broadcast_to(ratios, (n,) + shape))
        feasible = (per["shortfall_torque_nm"] <= SHORTFALL_TOL_NM) & ~per["overspeed"]
        shortfall_w = np.maximum(per["shortfall_torque_nm"], 0.0) * (v / c.params.vehicle.wheel_radius_m)[None]
        return (np.broadcast_to(per["motor_power_elec_w"], (n,) + shape), np.broadcast_to(feasible, (n,) + shape),
                np.broadcast_to(shortfall_w, (n,) + shape))

    def finish(self, selected: np.ndarray, feasible: np.ndarray) -> np.ndarray:
        sel = gearlib.feasible_kickdown(np.asarray(selected, dtype=int), feasible)
        return np.where(self.moving, sel, 1)

    def kick_down(self, sel: np.ndarray) -> np.ndarray:
        """The selected gears where they can deliver, elsewhere the nearest gear that can (1 at rest)."""
        c, v, a, t_w, scale, moving = (self.c, self.speed_mps, self.accel_mps2, self.wheel_torque_nm,
                                       self.final_ratio_scale, self.moving)
        if self.previous is not None:
            # the kick-down depends on the interval's inputs and selected gear alone: where both are as
            # before and the selection gives the gear kept then, that gear stands (it was feasible, or none was)
            kept, same = self.previous
            todo = Picked(moving & ~(same & (sel == kept)))
            out = np.where(moving, kept, 1)
            s_t = todo.get(sel)
            v_t, a_t = todo.get(v), todo.get(a)
            tw_t, sc_t = todo.get(t_w), todo.get(scale)
            ok = feasible_by_gear(c, v_t, a_t, tw_t, c.ratios[s_t - 1] * sc_t)
            bad = np.flatnonzero(~ok)
            if bad.size:
                s_t = np.array(s_t)
                s_t[bad] = gearlib.feasible_kickdown(s_t[bad], feasible_by_gear(
                    c, v_t[bad], a_t[bad], tw_t[bad], c.ratios[:, None] * sc_t[bad]), all_infeasible=True)
            todo.put(out, s_t)
            return out
        ok = feasible_by_gear(c, v, a, t_w, np.concatenate([[1.0], c.ratios])[sel] * scale)
        bad = Picked(~ok & moving)
        out = np.where(moving, sel, 1)
        if bad.size == 0:
            return out
        sub = gearlib.feasible_kickdown(bad.get(sel), feasible_by_gear(
            c, bad.get(v), bad.get(a), bad.get(t_w), c.ratios[:, None] * bad.get(scale)), all_infeasible=True)
        bad.put(out, sub)
        return out


def select_gears(c: Components, strategy: gearlib.GearStrategy, time_s: np.ndarray, dt_s: np.ndarray, v: np.ndarray,
                 a: np.ndarray, wheel_torque_nm: np.ndarray, final_ratio_scale: np.ndarray,
                 previous: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Gear per interval (shape of wheel_torque_nm, (k, N); 0 = disconnected) for a resolved strategy.

    `v`, `a` are (N,) or (k, N); `final_ratio_scale` (k, 1) multiplies the overall ratios (sweeps).
    `previous` = (gears, same): the gears of an earlier call on the same cycle and where (k, N) its
    interval inputs were the same; a gear that depends on those inputs only is kept there (the NEDC's
    prescribed gears everywhere; a scheduled gear wherever the schedule gives the gear kept).
    """
    return strategy.select(_Trace(c, time_s, dt_s, v, a, wheel_torque_nm, final_ratio_scale, previous))
