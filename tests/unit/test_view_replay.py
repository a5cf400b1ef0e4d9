"""`twin.view.replay`: the replay shows the run's own numbers at a cycle time, and the clock moves as told."""

from __future__ import annotations

import numpy as np
import pytest

from twin.errors import TwinInputError
from twin.render.record import RunRecord
from twin.view.replay import Replay, ReplayClock


def _record(n: int = 50, dt: float = 0.05, nq: int = 3) -> RunRecord:
    rng = np.random.default_rng(7)
    t = np.arange(n) * dt
    log = {"time_s": t, "speed_ref_mps": np.linspace(0.0, 10.0, n), "speed_mps": np.linspace(0.0, 9.5, n),
           "gear": np.repeat([1, 2], n // 2), "motor_speed_rad_s": rng.uniform(0, 500, n),
           "motor_torque_nm": rng.uniform(-50, 130, n), "battery_soc": np.linspace(1.0, 0.99, n),
           "battery_internal_power_w": rng.uniform(-5e3, 2e4, n)}
    traj_t = np.arange(n + 1) * dt
    qpos = rng.normal(size=(n + 1, nq))
    return RunRecord(traj_time_s=traj_t, qpos=qpos, log=log, cycle="test")


def test_sample_is_the_logged_step_that_contains_the_time():
    rec = _record()
    r = Replay(rec)
    for k in (0, 7, 24, 49):
        for frac in (0.0, 0.4, 0.999):
            s = r.sample(rec.log["time_s"][k] + frac * 0.05)
            assert s.index == k
            assert s.speed_kmh == pytest.approx(rec.log["speed_mps"][k] * 3.6, rel=1e-12)
            assert s.speed_ref_kmh == pytest.approx(rec.log["speed_ref_mps"][k] * 3.6, rel=1e-12)
            assert s.gear == rec.log["gear"][k]
            assert s.soc == rec.log["battery_soc"][k]
            assert s.battery_power_w == rec.log["battery_internal_power_w"][k]
            assert s.motor_torque_nm == rec.log["motor_torque_nm"][k]
            assert s.band_lo_kmh <= s.speed_ref_kmh <= s.band_hi_kmh


def test_qpos_is_linear_between_saved_states_and_clamped_at_the_ends():
    rec = _record()
    r = Replay(rec)
    np.testing.assert_array_equal(r.qpos(0.25), rec.qpos[5])  # 0.25 s = state 5 exactly
    np.testing.assert_allclose(r.qpos(0.275), 0.5 * (rec.qpos[5] + rec.qpos[6]), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(r.qpos(-3.0), rec.qpos[0])
    np.testing.assert_array_equal(r.qpos(99.0), rec.qpos[-1])


def test_a_trajectory_without_the_panel_signals_is_refused():
    rec = _record()
    log = dict(rec.log)
    del log["battery_soc"]
    with pytest.raises(TwinInputError, match="battery_soc"):
        Replay(RunRecord(traj_time_s=rec.traj_time_s, qpos=rec.qpos, log=log))


def test_first_second_behind_none_when_not_finite():
    rec = _record()
    assert Replay(rec, float("nan")).first_behind_s is None
    assert Replay(rec, None).first_behind_s is None
    assert Replay(rec, 1.25).first_behind_s == 1.25


def test_clock_plays_pauses_and_stops_at_the_end():
    c = ReplayClock(0.0, 10.0, at_s=2.0, playing=True, speed=2.0)
    assert c.advance(1.5) == pytest.approx(5.0)
    c.toggle()
    assert not c.playing and c.advance(3.0) == pytest.approx(5.0)  # paused: time stands
    c.toggle()
    assert c.advance(100.0) == 10.0 and not c.playing  # clamped, paused at the end
    assert c.toggle() and c.time_s == 0.0  # play again from the start
    assert c.seek(-4.0) == 0.0 and c.seek(12.0) == 10.0
    c.set_speed(0.5)
    c.seek(1.0)
    assert c.advance(2.0) == pytest.approx(2.0)
    with pytest.raises(TwinInputError):
        c.set_speed(0.0)
    with pytest.raises(TwinInputError):
        ReplayClock(5.0, 1.0)


def test_motor_map_lines_lie_on_their_efficiency_inside_the_envelope():
    """The panel's iso-efficiency lines: the motor map evaluated on their points gives the level (within the
    grid's linear interpolation: 0.02, reached on the 50 % line near standstill, where the efficiency is
    steepest), and no point lies above the drive envelope."""
    from twin.components import build_components
    from twin.config import load_vehicle
    from twin.units import RPM_TO_RAD_S
    from twin.view.panels import efficiency_contours

    comp = build_components(load_vehicle())
    mm = efficiency_contours(comp)
    assert len(mm["levels"]) >= 4
    for level, x_rpm, y_nm in mm["levels"]:
        assert x_rpm.size % 2 == 0  # pairs of points: segments
        w = x_rpm * RPM_TO_RAD_S
        eta = np.asarray(comp.motor_map.efficiency(w, y_nm), dtype=float)
        assert np.nanmax(np.abs(eta - level)) < 0.02, level
        assert np.all(y_nm <= np.asarray(comp.drive_torque_limit_nm(w)) + 1.0)
