"""Unit tests of twin.physics.motor: envelope, induction loss model, loss map and its CSV."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest

from twin.config import MotorLossModel, apply_overrides, load_vehicle
from twin.errors import TwinInputError
from twin.physics.motor import (
    MotorMap,
    flux_fraction,
    induction_loss_breakdown,
    induction_loss_w,
    loss_map_from_model,
    torque_limit_nm,
)

REPO = Path(__file__).resolve().parents[2]
VAN = load_vehicle(REPO / "models" / "van" / "params.yaml")
SHIPPED_MAP = VAN.motor_map_path

# The shipped van's envelope (models/van/params.yaml, motor section).
PEAK_TORQUE_NM = VAN.motor.peak_torque_nm
PEAK_POWER_W = VAN.motor.peak_power_w
MAX_SPEED_RAD_S = VAN.motor.max_speed_rad_s
RATED_POWER_W = VAN.motor.rated_power_w  # 15 hp
RATED_SPEED_RAD_S = VAN.motor.rated_speed_rad_s  # 1750 rpm, the calibration point (MOTOR.md)


def _loss_params() -> MotorLossModel:
    return VAN.motor.loss_model


def _envelope(speed_rad_s):
    return torque_limit_nm(speed_rad_s, PEAK_TORQUE_NM, PEAK_POWER_W, MAX_SPEED_RAD_S,
                           VAN.motor.speed_limit_taper_fraction * MAX_SPEED_RAD_S)


def _envelope_grid(n_speed: int = 120, n_torque: int = 80) -> tuple[np.ndarray, np.ndarray]:
    """Operating points strictly inside the motoring envelope (speed > 0, 0 < T <= T_env)."""
    w = np.linspace(2.0, MAX_SPEED_RAD_S, n_speed)[:, None]
    frac = np.linspace(0.02, 1.0, n_torque)[None, :]
    t = frac * _envelope(w)
    return np.broadcast_to(w, t.shape), t


# ---- envelope ------------------------------------------------------------------------------


def _hand_envelope(speed_rad_s):
    """The envelope of a drive with 137.5 N m, 25.92 kW and 386 rad/s (hand-calculation inputs)."""
    return torque_limit_nm(speed_rad_s, 137.5, 25920.0, 386.0, 0.02 * 386.0)


def test_envelope_hand_values():
    # Hand calculation: below base (188.5 rad/s) the torque limit governs; above it P/w;
    # above w_max the taper is 2 % of 386 = 7.72 rad/s wide, starting from 25920/386 N m.
    speeds = np.array([100.0, 300.0, 390.0, 400.0, -300.0, 0.0])
    expected = np.array(
        [137.5, 25920.0 / 300.0, (25920.0 / 386.0) * (1.0 - 4.0 / 7.72), 0.0, 86.4, 137.5]
    )
    np.testing.assert_allclose(_hand_envelope(speeds), expected, rtol=1e-12, atol=1e-12)
    assert isinstance(_hand_envelope(300.0), float)
    assert _hand_envelope(np.zeros((2, 3))).shape == (2, 3)


def test_envelope_explicit_taper_and_bad_input():
    # 10 rad/s taper: halfway at 391 rad/s.
    got = torque_limit_nm(391.0, 137.5, 25920.0, 386.0, taper_rad_s=10.0)
    assert got == pytest.approx(0.5 * 25920.0 / 386.0, rel=1e-12)
    with pytest.raises(ValueError, match="peak_torque_nm"):
        torque_limit_nm(100.0, 0.0, 25920.0, 386.0, 7.72)


# ---- loss model ----------------------------------------------------------------------------


def _hand_breakdown(w: float, t: float, p: MotorLossModel) -> dict[str, float]:
    """Independent scalar re-derivation of the model equations (see MOTOR.md)."""
    phi = 1.0 if w <= p.base_speed_rad_s else p.base_speed_rad_s / w
    iq = abs(t) / (p.torque_constant_nm_per_a * phi)
    id_ = p.magnetising_current_a * phi
    f_hz = p.pole_pairs * w / (2.0 * math.pi)
    return {
        "copper_w": p.n_phases * (p.stator_resistance_ohm * (iq**2 + id_**2) + p.rotor_resistance_ohm * iq**2),
        "iron_w": (p.hysteresis_w_per_hz * f_hz + p.eddy_w_per_hz2 * f_hz**2) * phi**2,
        "mechanical_w": p.friction_w_per_rad_s * w + p.windage_w_s2_per_rad2 * w**2,
        "inverter_w": p.n_phases * 0.9003163161571061 * p.inverter_threshold_v * math.hypot(iq, id_),
        "fixed_w": p.fixed_loss_w,
    }


@pytest.mark.parametrize(
    ("speed_rad_s", "torque_nm"),
    [(188.5, 46.0), (377.0, 23.0), (377.0, -23.0), (0.0, 80.0), (90.0, 0.0)],
)
def test_breakdown_matches_hand_calculation_and_sums(speed_rad_s, torque_nm):
    # At (188.5, 46): phi = 1, I_q = 100 A, I_d = 45 A; at 377 rad/s: phi = 0.5, I_q = 100 A, I_d = 22.5 A.
    p = _loss_params()
    parts = induction_loss_breakdown(speed_rad_s, torque_nm, p)
    hand = _hand_breakdown(speed_rad_s, torque_nm, p)
    assert set(parts) == set(hand)
    for key, value in hand.items():
        assert float(parts[key]) == pytest.approx(value, rel=1e-12, abs=1e-12), key
    total = induction_loss_w(speed_rad_s, torque_nm, p)
    assert total == pytest.approx(sum(float(v) for v in parts.values()), rel=1e-14)


def test_breakdown_sums_on_arrays_and_is_nonnegative():
    p = _loss_params()
    rng = np.random.default_rng(0)
    w = rng.uniform(-450.0, 450.0, (50, 40))
    t = rng.uniform(-160.0, 160.0, (50, 40))
    parts = induction_loss_breakdown(w, t, p)
    total = induction_loss_w(w, t, p)
    np.testing.assert_allclose(sum(parts.values()), total, rtol=1e-14)
    assert all(np.all(v >= 0.0) for v in parts.values())
    assert total.shape == (50, 40)
    # Symmetric quadrants: |T| and |w| only.
    np.testing.assert_allclose(induction_loss_w(w, -t, p), total, rtol=1e-14)


def test_flux_fraction_field_weakening():
    np.testing.assert_allclose(flux_fraction(np.array([0.0, 100.0, 188.5, 377.0, -377.0]), 188.5), [1, 1, 1, 0.5, 0.5])


def test_params_validation():
    with pytest.raises(TwinInputError, match="motor.loss_model.stator_resistance_ohm must be >= 0"):
        apply_overrides(VAN, ["motor.loss_model.stator_resistance_ohm=-1.0"])
    with pytest.raises(TwinInputError, match="motor.loss_model.pole_pairs must be a whole number"):
        apply_overrides(VAN, ["motor.loss_model.pole_pairs=1.5"])
    with pytest.raises(TwinInputError, match="motor.loss_model.pole_pairs must be >= 1"):
        apply_overrides(VAN, ["motor.loss_model.pole_pairs=0"])
    with pytest.raises(TwinInputError, match="motor.loss_source must be one of map, model"):
        apply_overrides(VAN, ["motor.loss_source=table"])


def test_calibration_figures():
    p = _loss_params()
    # Rated point: 11.19 kW at 1750 rpm, band 0.88..0.90 (calibrated to 0.892).
    t_rated = RATED_POWER_W / RATED_SPEED_RAD_S
    eta_rated = RATED_POWER_W / (RATED_POWER_W + induction_loss_w(RATED_SPEED_RAD_S, t_rated, p))
    assert 0.88 <= eta_rated <= 0.90
    # Peak inside the envelope: 0.90..0.92, mid speed, mid/high torque.
    w, t = _envelope_grid(200, 150)
    eta = w * t / (w * t + induction_loss_w(w, t, p))
    k = np.unravel_index(np.argmax(eta), eta.shape)
    assert 0.90 <= eta[k] <= 0.92
    assert 150.0 <= w[k] <= 300.0
    assert t[k] >= 0.5 * _envelope(w[k])
    # Poor at low speed, low torque; fixed loss 50..100 W.
    assert 500.0 / (500.0 + induction_loss_w(50.0, 10.0, p)) < 0.70  # 50 rad/s x 10 N m = 500 W
    assert 50.0 <= p.fixed_loss_w <= 100.0


# ---- map: interpolation --------------------------------------------------------------------


def _bilinear_fn(w, t):
    return 1000.0 + 2.0 * w + 5.0 * t + 0.1 * w * t  # > 0 on the grid below


def _bilinear_map() -> MotorMap:
    speeds = np.array([0.0, 7.0, 50.0, 51.0, 200.0, 400.0])  # deliberately non-uniform
    torques = np.array([-20.0, -3.0, 0.0, 4.5, 20.0])
    return MotorMap(speeds, torques, _bilinear_fn(speeds[:, None], torques[None, :]))


def test_bilinear_exact_on_bilinear_function():
    m = _bilinear_map()
    rng = np.random.default_rng(1)
    w = rng.uniform(0.0, 400.0, 5000)
    t = rng.uniform(-20.0, 20.0, 5000)
    np.testing.assert_allclose(m.loss_w(w, t), _bilinear_fn(w, t), rtol=1e-12)
    # Grid nodes exactly, scalars give floats, shapes are kept.
    assert m.loss_w(50.0, 4.5) == pytest.approx(_bilinear_fn(50.0, 4.5), rel=1e-14)
    assert isinstance(m.loss_w(10.0, 1.0), float)
    assert m.loss_w(w.reshape(50, 100), 1.0).shape == (50, 100)


def test_clamping_and_negative_speed():
    m = _bilinear_map()
    # Outside the grid: value at the nearest edge.
    assert m.loss_w(500.0, 30.0) == pytest.approx(_bilinear_fn(400.0, 20.0), rel=1e-14)
    assert m.loss_w(123.0, -99.0) == pytest.approx(_bilinear_fn(123.0, -20.0), rel=1e-14)
    # Reverse rotation uses point symmetry L(-w, T) = L(w, -T).
    assert m.loss_w(-123.0, 7.0) == pytest.approx(_bilinear_fn(123.0, -7.0), rel=1e-14)


def test_interpolation_is_fast():
    m = MotorMap.from_csv(SHIPPED_MAP)
    rng = np.random.default_rng(2)
    w = rng.uniform(0.0, 400.0, 200_000)
    t = rng.uniform(-140.0, 140.0, 200_000)
    start = time.perf_counter()
    m.loss_w(w, t)
    assert time.perf_counter() - start < 0.25  # typically ~10 ms; generous for slow CI


def test_electrical_power_and_efficiency_definitions():
    m = _bilinear_map()
    w = np.array([100.0, 100.0, 100.0, 0.0])
    t = np.array([10.0, -10.0, 0.0, 10.0])
    loss = _bilinear_fn(w, t)
    np.testing.assert_allclose(m.electrical_power_w(w, t), t * w + loss, rtol=1e-13)
    eta = m.efficiency(w, t)
    assert eta[0] == pytest.approx(1000.0 / (1000.0 + loss[0]), rel=1e-13)
    assert eta[1] == pytest.approx(max(0.0, (1000.0 - loss[1]) / 1000.0), abs=1e-13)  # loss > 1000 W -> 0
    assert np.isnan(eta[2]) and np.isnan(eta[3])


# ---- shipped map ---------------------------------------------------------------------------


def test_shipped_map_matches_model_and_covers_envelope():
    # The shipped CSV is the loss model of params.yaml (motor.loss_model) on its grid (motor.map_grid):
    # regenerate with models/van/make_motor_map.py after changing either.
    m = MotorMap.from_csv(SHIPPED_MAP)
    assert m.speed_rad_s.size * m.torque_nm.size >= 40 * 50
    assert m.speed_rad_s[-1] >= 1.02 * MAX_SPEED_RAD_S
    assert m.torque_nm[0] <= -PEAK_TORQUE_NM and m.torque_nm[-1] >= PEAK_TORQUE_NM
    model = loss_map_from_model(VAN.motor.loss_model, VAN.motor.map_grid)
    np.testing.assert_array_equal(m.speed_rad_s, model.speed_rad_s)
    np.testing.assert_array_equal(m.torque_nm, model.torque_nm)
    # the CSV keeps the shortest round-trip repr, so only the last bit may differ
    np.testing.assert_allclose(m.loss_grid_w, model.loss_grid_w, rtol=1e-14, atol=0.0)


def test_loss_source_model_builds_the_map_in_memory_and_follows_overrides():
    from twin.components import build_components

    as_model = apply_overrides(VAN, ["motor.loss_source=model"])
    shipped = build_components(VAN).motor_map
    built = build_components(as_model).motor_map
    np.testing.assert_allclose(built.loss_grid_w, shipped.loss_grid_w, rtol=1e-14, atol=0.0)
    # the same coefficients give the same cached map; a changed coefficient moves the loss by the hand
    # amount: P_0 enters every node additively
    again = build_components(apply_overrides(VAN, ["motor.loss_source=model"])).motor_map
    assert again is built
    more = build_components(apply_overrides(
        as_model, [f"motor.loss_model.fixed_loss_w={VAN.motor.loss_model.fixed_loss_w + 50.0}"])).motor_map
    np.testing.assert_allclose(more.loss_grid_w - built.loss_grid_w, 50.0, rtol=1e-9)
    # the grid must cover the envelope when the map is built from the model
    with pytest.raises(TwinInputError, match="motor.map_grid.speed_max_rad_s"):
        apply_overrides(as_model, ["motor.map_grid.speed_max_rad_s=300"])


def test_shipped_map_efficiency_over_envelope_both_quadrants():
    m = MotorMap.from_csv(SHIPPED_MAP)
    w, t = _envelope_grid()
    assert np.all(m.loss_w(w, t) >= 0.0) and np.all(m.loss_w(w, -t) >= 0.0)
    eta_mot = m.efficiency(w, t)
    assert np.all((eta_mot > 0.0) & (eta_mot <= 1.0))
    eta_gen = m.efficiency(w, -t)
    assert np.all((eta_gen >= 0.0) & (eta_gen < 1.0))
    # Generating at full envelope torque returns power (eta > 0) from 20 rad/s up.
    w_edge = np.linspace(20.0, MAX_SPEED_RAD_S, 100)
    eta_edge = m.efficiency(w_edge, -_envelope(w_edge))
    assert np.all((eta_edge > 0.0) & (eta_edge < 1.0))
    # Rated point through the map (off-grid, interpolated): same band as the model.
    t_rated = RATED_POWER_W / RATED_SPEED_RAD_S
    assert 0.88 <= m.efficiency(RATED_SPEED_RAD_S, t_rated) <= 0.90


# ---- map: CSV ------------------------------------------------------------------------------


def test_csv_round_trip(tmp_path):
    speeds = np.linspace(0.0, 400.0, 9)
    torques = np.linspace(-140.0, 140.0, 7)
    m = MotorMap.from_model(_loss_params(), speeds, torques)
    path = tmp_path / "map.csv"
    m.to_csv(path, comment="provenance line 1\nline 2")
    text = path.read_text()
    assert text.startswith("# provenance line 1\n# line 2\nspeed_rad_s,torque_nm,loss_w\n")
    back = MotorMap.from_csv(path)
    np.testing.assert_array_equal(back.speed_rad_s, m.speed_rad_s)
    np.testing.assert_array_equal(back.torque_nm, m.torque_nm)
    np.testing.assert_array_equal(back.loss_grid_w, m.loss_grid_w)
    assert back.source == str(path)
    # Rows out of grid order are refused with the line (the axes are read off the file in order): the header
    # is line 1, the 7 torques at 400 rad/s lines 2-8, so 350 rad/s comes on line 9.
    lines = text.splitlines()
    rows = lines[3:]
    shuffled = tmp_path / "shuffled.csv"
    shuffled.write_text("\n".join([lines[2], *rows[::-1]]) + "\n")
    with pytest.raises(TwinInputError, match=r"line 9: speed 350.0 rad/s after 400.0 rad/s: the speed axis must "
                                             r"increase"):
        MotorMap.from_csv(shuffled)


_GOOD_ROWS = [f"{s},{t},{1.0 + s + t + 10.0}" for s in (0.0, 10.0, 20.0) for t in (-5.0, 0.0, 5.0)]


def _shift_first_speed(row: str) -> str:
    """Move the 0 rad/s rows of the good grid to 1 rad/s."""
    return "1.0" + row[3:] if row.startswith("0.0,") else row


def _bad_csv_cases() -> dict[str, tuple[str, str]]:
    header = "speed_rad_s,torque_nm,loss_w"
    good = [header, *_GOOD_ROWS]
    return {
        "missing_column": ("speed_rad_s,torque_nm,loss\n" + "\n".join(_GOOD_ROWS), "missing column"),
        "nan": ("\n".join([*good[:-1], "20.0,5.0,nan"]), "non-finite"),
        "non_numeric": ("\n".join([*good[:-1], "20.0,5.0,abc"]), "non-numeric"),
        "negative_loss": ("\n".join([*good[:-1], "20.0,5.0,-1.0"]), "negative"),
        "incomplete": ("\n".join(good[:-1]), "incomplete"),
        "irregular": ("\n".join([*good[:-1], "20.0,4.0,1.0"]), "incomplete"),
        "duplicate": ("\n".join([*good, good[-1]]), "duplicate"),
        "one_speed": ("\n".join([header, "0.0,-5.0,1.0", "0.0,5.0,1.0"]), "at least 2"),
        "field_count": ("\n".join([*good[:-1], "20.0,5.0"]), "fields"),
        "no_header": ("# only a comment\n", "no header"),
        "speed_not_from_zero": ("\n".join([header, *(_shift_first_speed(r) for r in _GOOD_ROWS)]), "start at 0"),
        "no_generating_quadrant": ("\n".join([header, *(r for r in _GOOD_ROWS if ",-5.0," not in r)]),
                                   "missing quadrant: no generating (torque < 0) torques"),
        "no_motoring_quadrant": ("\n".join([header, *(r for r in _GOOD_ROWS if ",5.0," not in r)]),
                                 "missing quadrant: no motoring (torque > 0) torques"),
        "speed_axis_back": ("\n".join([header, *_GOOD_ROWS[3:6], *_GOOD_ROWS[:3], *_GOOD_ROWS[6:]]),
                            "line 5: speed 0.0 rad/s after 10.0 rad/s: the speed axis must increase"),
        "torque_axis_back": ("\n".join([header, _GOOD_ROWS[1], _GOOD_ROWS[0], *_GOOD_ROWS[2:]]),
                             "line 3: torque -5.0 N m after 0.0 N m: the torque axis must increase"),
        "efficiency_above_1": ("\n".join([*good[:-1], "20.0,5.0,-10.0"]),
                               "line 10: speed 20.0 rad/s, torque 5.0 N m: negative loss_w -10.0 W (an efficiency "
                               "of 1.111, outside (0, 1])"),
        "inf": ("\n".join([*good[:-1], "20.0,5.0,inf"]), "line 10: non-finite value 'inf' (NaN or inf)"),
    }


@pytest.mark.parametrize("case", sorted(_bad_csv_cases()))
def test_bad_csv_raises(tmp_path, case):
    text, word = _bad_csv_cases()[case]
    path = tmp_path / f"{case}.csv"
    path.write_text(text + "\n")
    with pytest.raises(TwinInputError) as info:
        MotorMap.from_csv(path)
    msg = str(info.value)
    assert word in msg
    assert str(path) in msg
    assert "\n" not in msg


def test_map_size_limits(tmp_path, monkeypatch):
    """A map over twin.limits.MAX_MAP_FILE_BYTES or MAX_MAP_NODES is refused before it is read in full."""
    from twin import limits

    path = tmp_path / "good.csv"
    path.write_text("speed_rad_s,torque_nm,loss_w\n" + "\n".join(_GOOD_ROWS) + "\n")
    MotorMap.from_csv(path)  # the baseline reads
    monkeypatch.setattr(limits, "MAX_MAP_NODES", 8)
    with pytest.raises(TwinInputError, match=f"{path}: line 10: more than 8 grid nodes, the limit"):
        MotorMap.from_csv(path)
    monkeypatch.setattr(limits, "MAX_MAP_FILE_BYTES", 100)
    with pytest.raises(TwinInputError, match=f"{path}: motor map file of {path.stat().st_size} bytes, more than the "
                                             "limit of 100"):
        MotorMap.from_csv(path)


def test_missing_file_raises(tmp_path):
    path = tmp_path / "nope.csv"
    with pytest.raises(TwinInputError, match="not found") as info:
        MotorMap.from_csv(path)
    assert str(path) in str(info.value)


def test_good_csv_baseline(tmp_path):
    # The mutations above start from this valid file.
    path = tmp_path / "good.csv"
    path.write_text("# comment\n\nspeed_rad_s,torque_nm,loss_w\n" + "\n".join(_GOOD_ROWS) + "\n")
    m = MotorMap.from_csv(path)
    assert m.loss_grid_w.shape == (3, 3)
    assert m.loss_w(10.0, 0.0) == pytest.approx(21.0)


def test_generating_torque_for_power_inverts_the_map():
    """Cutting regeneration back to a given electrical power: P(T) = T w + L(w, T) hits the target, to
    1e-9 W, and the torque agrees with a plain bisection on P written here (60 halvings) to 1e-9 N m."""
    m = MotorMap.from_csv(SHIPPED_MAP)
    rng = np.random.default_rng(7)
    w = rng.uniform(20.0, MAX_SPEED_RAD_S, 400)
    t_from = -rng.uniform(5.0, PEAK_TORQUE_NM, 400)
    p_from = t_from * w + m.loss_w(w, t_from)
    keep = p_from < 0.0
    w, t_from, p_from = w[keep], t_from[keep], p_from[keep]
    target = p_from * rng.uniform(0.0, 1.0, w.size)  # between the offered power and 0
    t = m.generating_torque_for_power_nm(w, target, t_from)
    assert np.all((t >= t_from) & (t <= 0.0))
    np.testing.assert_allclose(t * w + m.loss_w(w, t), target, rtol=0.0, atol=1e-9)
    for k in range(0, w.size, 37):
        lo, hi = float(t_from[k]), 0.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if mid * w[k] + m.loss_scalar_w(float(w[k]), mid) < target[k]:
                lo = mid
            else:
                hi = mid
        assert t[k] == pytest.approx(hi, abs=1e-9)


def test_generator_script_reproduces_the_shipped_map_from_params(tmp_path, capsys):
    """models/van/make_motor_map.py, run on the shipped params.yaml, writes exactly the shipped CSV's data and
    the coefficients of params.yaml in its header."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_motor_map", REPO / "models" / "van" / "make_motor_map.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    out = tmp_path / "map.csv"
    assert script.main(["--params", str(REPO / "models" / "van" / "params.yaml"), "--out", str(out)]) == 0
    assert "rated point" in capsys.readouterr().out

    def data(path):
        return [ln for ln in Path(path).read_text().splitlines() if not ln.startswith("#")]

    assert data(out) == data(SHIPPED_MAP)
    header = Path(out).read_text().splitlines()[:12]
    assert any(f"fixed_loss_w={VAN.motor.loss_model.fixed_loss_w!r}" in ln for ln in header)
    assert Path(out).read_text() == SHIPPED_MAP.read_text()  # the shipped file is the script's output, header too


def test_base_speed_is_checked_against_the_envelope_corner() -> None:
    """`motor.loss_model.base_speed_rad_s` is a rounded copy of peak_power_w / peak_torque_nm (25920 W /
    137.5 N m = 188.51 rad/s): `twin check` accepts the shipped 188.5 and names a base speed off the corner."""
    from twin.lab.checks import BASE_SPEED_REL_TOL, conflicts

    p = load_vehicle()
    corner = p.motor.peak_power_w / p.motor.peak_torque_nm
    assert corner == pytest.approx(25920.0 / 137.5, rel=1e-12)
    assert abs(p.motor.loss_model.base_speed_rad_s - corner) <= BASE_SPEED_REL_TOL * corner
    assert not [c for c in conflicts(p) if "base speed" in c]
    off = apply_overrides(p, [f"motor.loss_model.base_speed_rad_s={corner * (1 + 2 * BASE_SPEED_REL_TOL)!r}"])
    (line,) = [c for c in conflicts(off) if "base speed" in c]
    assert f"{corner:.2f} rad/s" in line
