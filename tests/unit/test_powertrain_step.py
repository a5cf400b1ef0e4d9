"""The forward model's control step on the shared powertrain (`twin.powertrain.step_command`), the rotor
synchroniser law both models use (`rotor_sync_fraction`), and what the gear strategies answer.

The float form (the step loop's) and the array form of the command are one set of equations: they are
compared element by element over the operating range; both are checked against hand-written relations."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from twin.backward.model import _rotor_speeds
from twin.components import build_components
from twin.config import load_vehicle
from twin.gears import Fixed, Optimal, Prescribed, Schedule, ScheduleShifter, parse_strategy
from twin.cycles import NEDC_GEARS, load_cycle
from twin.physics import driveline
from twin.powertrain import rotor_sync_fraction, step_command
from twin.units import KPH_TO_MPS

DT = 0.05


@pytest.fixture(scope="module")
def van():  # noqa: ANN201
    p = load_vehicle()
    return p, build_components(p)


def _envelopes(c, wm: float) -> tuple[float, float]:  # noqa: ANN001
    return float(c.drive_torque_limit_nm(wm)), float(c.regen_torque_limit_nm(wm))


def test_float_and_array_forms_agree_over_the_operating_range(van) -> None:  # noqa: ANN001
    p, c = van
    f_cmd, a_cmd = step_command(c, DT), step_command(c, DT, array=True)
    gb = [0.0] + list(p.driveline.gear_ratios)
    ratios = [0.0] + [float(x) for x in c.ratios]
    rows = []
    for pedal, v, gear, alpha, p_chg in itertools.product(
            (-1.0, -0.4, -0.05, 0.0, 0.3, 1.0), (0.0, 0.5, 1.5, 2.5, 8.0, 25.0), range(len(ratios)),
            (-40.0, 0.0, 55.0), (math.inf, 20_000.0, 500.0, 0.0)):
        wm = v / p.vehicle.wheel_radius_m * ratios[gear]
        t_up, t_lo = _envelopes(c, wm) if gear else (0.0, 0.0)
        inv = 1.0 / ratios[gear] if gear else 0.0
        rows.append((pedal, v, wm, alpha, ratios[gear], inv, gb[gear], t_up, t_lo, p_chg))
    floats = np.array([f_cmd(*r) for r in rows])
    cols = [np.array(col, dtype=float) for col in zip(*rows)]
    arrays = np.stack(a_cmd(*cols), axis=1)
    np.testing.assert_allclose(arrays, floats, rtol=1e-12, atol=1e-9)
    assert np.any(floats[:, 1] < 0.0) and np.any(floats[:, 0] < 0.0) and np.any(floats[:, 2] != 0.0)


def test_command_against_hand_written_relations(van) -> None:  # noqa: ANN001
    p, c = van
    cmd = step_command(c, DT)
    eta, r_w, b = c.eta, p.vehicle.wheel_radius_m, p.braking
    i3, gb3 = float(c.ratios[2]), p.driveline.gear_ratios[2]
    v = 15.0  # above the regeneration fade: the whole share goes to the motor
    wm = v / r_w * i3
    t_up, t_lo = _envelopes(c, wm)
    # accelerator: the pedal's share of the envelope, no friction, loss (1 - eta) of the gearbox torque
    t_m, t_f, t_l = cmd(0.4, v, wm, 10.0, i3, 1.0 / i3, gb3, t_up, t_lo, math.inf)
    assert t_m == pytest.approx(0.4 * t_up, rel=1e-12) and t_f == 0.0
    j_m = c.inertias.motor_side_kg_m2
    assert t_l == pytest.approx(-(1.0 - eta) * (t_m - j_m * 10.0) * gb3, rel=1e-12)
    # light brake: regeneration carries share x demand through the driveline, friction the rest
    pedal = -0.05
    t_w = pedal * b.friction_max_decel_mps2 * p.vehicle.mass_kg * r_w
    t_m, t_f, _ = cmd(pedal, v, wm, 0.0, i3, 1.0 / i3, gb3, t_up, t_lo, math.inf)
    assert t_m == pytest.approx(max(t_w * b.regen_share * eta / i3, -t_lo), rel=1e-12)
    assert t_f == pytest.approx(min(0.0, t_w - t_m * i3 / eta), abs=1e-9)
    # a battery that takes little: the electrical power of the cut-back torque is what it accepts
    t_m, t_f2, _ = cmd(pedal, v, wm, 0.0, i3, 1.0 / i3, gb3, t_up, t_lo, 2000.0)
    assert t_m * wm + c.motor_map.loss_scalar_w(wm, t_m) == pytest.approx(-2000.0, rel=1e-6)
    assert t_f2 < t_f  # the friction brakes take what regeneration no longer does
    # the stop clamp: at a crawl the friction brakes stop the van within the step, no more
    v_slow = 0.01
    _, t_f, _ = cmd(-1.0, v_slow, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.inf)
    m_stop = p.vehicle.mass_kg * (p.vehicle.mass_factor_wheels + p.vehicle.mass_factor_motor_coef * float(c.ratios[0]) ** 2)
    assert t_f == pytest.approx(-m_stop * v_slow * r_w / DT, rel=1e-12)
    # below the fade's end speed nothing regenerates
    v_fade = 0.5 * b.regen_fade_end_kph * KPH_TO_MPS
    wm_f = v_fade / r_w * i3
    t_m, _, _ = cmd(-0.5, v_fade, wm_f, 0.0, i3, 1.0 / i3, gb3, *_envelopes(c, wm_f), math.inf)
    assert t_m == 0.0


def test_rotor_synchroniser_is_one_law_for_both_models() -> None:
    """The backward model's rotor speeds in neutral are the forward motor's law applied step after step:
    w <- w + (w_target - w) f, f = rotor_sync_fraction(dt, time left), for a shift gap and a spin-down."""
    r_m, shift_s, spin_s = 0.3, 0.5, 1.0
    n = 40
    t = np.arange(n + 1) * DT
    speeds = np.linspace(10.0, 12.0, n + 1)
    ratio = np.full(n, 8.0)
    ratio[10:20] = 0.0  # a 0.5-s shift gap, then a 6.0 ratio
    ratio[20:30] = 6.0
    ratio[30:] = 0.0  # neutral with no gear to come: spin down
    _, w_end, _ = _rotor_speeds(speeds, ratio, r_m, np.full(n, DT), shift_s, spin_s)
    w = speeds[10] / r_m * 8.0
    for k in range(10, 20):
        w += (speeds[20] / r_m * 6.0 - w) * rotor_sync_fraction(DT, t[20] - t[k])
        assert w_end[k] == pytest.approx(w, rel=1e-12)
    assert w_end[19] == pytest.approx(speeds[20] / r_m * 6.0, rel=1e-12)  # at the gear's speed as it engages
    w = speeds[30] / r_m * 6.0
    for k in range(30, n):
        w += (0.0 - w) * rotor_sync_fraction(DT, spin_s)
        assert w_end[k] == pytest.approx(w, rel=1e-12)
    assert rotor_sync_fraction(DT, 0.0) == 1.0 and rotor_sync_fraction(np.array([DT]), np.array([0.0]))[0] == 1.0


def test_driving_force_is_torque_through_the_driveline(van) -> None:  # noqa: ANN001
    p, c = van
    i1 = float(c.ratios[0])
    assert driveline.driving_force_n(300.0, i1, c.eta, p.vehicle.wheel_radius_m) == pytest.approx(
        300.0 * i1 * c.eta / p.vehicle.wheel_radius_m, rel=1e-15)


def test_the_gear_at_time_t_has_one_definition() -> None:
    """`planned(start, span)`: the prescribed gear at the span's middle, the table's ends beyond it; the
    backward intervals and the forward shifts both ask through it."""
    s = Prescribed(NEDC_GEARS)
    start = np.array([-5.0, 0.0, 54.6, 55.2, 1179.9])
    np.testing.assert_array_equal(s.planned(start, 1.0), NEDC_GEARS.at(np.clip(start + 0.5, 0.0, 1180.0)))
    assert s.repair_gears(start, 1.0).tolist() == s.planned(start, 1.0).tolist()
    assert s.follows_plan and Fixed(3).follows_plan and not Schedule().follows_plan
    assert Fixed(3).planned(start, 1.0).tolist() == [3] * 5
    assert Schedule().planned(start, 1.0) is None and Optimal().repair_gears(start, 1.0) is None


def test_the_schedule_shifter_is_the_schedules(van) -> None:  # noqa: ANN001
    p, c = van

    class Demand:
        schedule = c.schedule

    want = parse_strategy("schedule", load_cycle("wltc1"), c.n_gears).shifter(Demand())
    ref = ScheduleShifter(c.schedule)
    speeds = np.abs(np.sin(np.linspace(0.0, 20.0, 400))) * 25.0
    assert [want(k, float(v), 0.0) for k, v in enumerate(speeds)] == [ref.update(float(v)) for v in speeds]
