"""Unit tests for twin.physics.battery (Tremblay-Dessaint pack model, study Sec. 4.2 eq. 9/10).

Every expected value comes from an independent calculation in the test (a plain Python loop,
numpy.linalg.solve, a hand-written formula) or from the reference numbers of
``standards.md`` section 6, not from the code under test.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import twin
from twin.errors import TwinInputError
from twin.physics.battery import (
    GMTA_E1_DATASHEET,
    GMTA_E1_LIMITS,
    BatteryLimits,
    BatteryState,
    TremblayParams,
    battery_step,
    current_from_power_a,
    filter_alpha,
    first_order_lag,
    gmta_e1_params,
    lag_step,
    open_circuit_voltage_v,
    simulate_power_profile,
    terminal_voltage_v,
    tremblay_params_from_datasheet,
)

P = gmta_e1_params()
# Limits with a high maximum voltage, to isolate the SOC logic from the over-voltage limit
# (with the project's 130 V the rest voltage at SOC 1, E0 + A = 133.5 V, blocks all charging).
LIMITS_SOC_ONLY = BatteryLimits(v_max_v=200.0)


def _solve_3_points(v_full: float, v_exp: float, v_nom: float, q: float, q_nom: float, q_exp: float,
                    r: float, i_n: float) -> tuple[float, float, float, float]:
    """Independent 3 x 3 solve of standards.md 6.2 (numpy.linalg.solve)."""
    b = 3.0 / q_exp
    rows = [[1.0, -q / (q - it) * (it + i_n), math.exp(-b * it)] for it in (0.0, q_exp, q_nom)]
    e0, k, a = np.linalg.solve(np.array(rows), np.array([v_full, v_exp, v_nom]) + r * i_n)
    return float(e0), float(k), float(a), b


def _wltc3b_power_w(scale: float = 1.0) -> np.ndarray:
    """A WLTC-like battery power profile: road load of the van on WLTC class 3b, 1 s steps."""
    path = Path(twin.__file__).parent / "data" / "cycles" / "wltc_class3b.csv"
    data = np.genfromtxt(path, delimiter=",", names=True, usecols=(0, 1))
    v_mps = data["speed_kmh"] / 3.6
    a_mps2 = np.gradient(v_mps)
    force_n = 1370.0 * a_mps2 + 1370.0 * 9.81 * 0.015 * (v_mps > 0) + 0.5 * 1.2 * 0.436 * 2.15 * v_mps**2
    wheel_w = force_n * v_mps
    return scale * np.where(wheel_w > 0.0, wheel_w / 0.85, wheel_w * 0.85)


def _run_steps(power_w: np.ndarray, dt_s: np.ndarray | float, soc0: float, limits: BatteryLimits,
               i_filt0_a: float = 0.0) -> dict[str, np.ndarray]:
    """The forward model over a profile, recording the start-of-step state."""
    state = BatteryState.from_soc(soc0, P, i_filt_a=i_filt0_a)
    dts = np.broadcast_to(np.asarray(dt_s, dtype=float), power_w.shape)
    rec: dict[str, list[float]] = {k: [] for k in ("i", "v", "e", "loss", "it", "ifilt", "ov", "oc", "uv", "soc")}
    for pk, dk in zip(power_w.tolist(), dts.tolist()):
        rec["it"].append(state.it_ah)
        rec["ifilt"].append(state.i_filt_a)
        i, v, e, loss, flags = battery_step(state, pk, dk, P, limits)
        for key, val in (("i", i), ("v", v), ("e", e), ("loss", loss), ("ov", flags.over_voltage),
                         ("oc", flags.over_current), ("uv", flags.under_voltage), ("soc", flags.soc_limit)):
            rec[key].append(val)
    out = {k: np.array(v) for k, v in rec.items()}
    out["it_final"] = np.array(state.it_ah)
    return out


# ------------------------------------------------------------------------------ parameters
def test_gmta_e1_parameters_match_standards_md() -> None:
    # standards.md 6.3: E0 = 117.96 V, K = 5.29e-4 V/Ah, A = 15.52 V, B = 0.01154 1/Ah.
    assert P.e0_v == pytest.approx(117.96, abs=0.01)
    assert P.k_v_per_ah == pytest.approx(5.29e-4, rel=2e-3)
    assert P.a_v == pytest.approx(15.52, abs=0.01)
    assert P.b_per_ah == pytest.approx(0.01154, rel=5e-4)
    assert (P.q_ah, P.r_ohm, P.tau_s) == (304.0, 0.07, 10.0)
    e0, k, a, b = _solve_3_points(122.2, 106.0, 105.0, 304.0, 275.0, 260.0, 0.07, 160.0)
    assert (P.e0_v, P.k_v_per_ah, P.a_v, P.b_per_ah) == pytest.approx((e0, k, a, b), rel=1e-10)


def test_a123_example_matches_standards_md() -> None:
    # standards.md 6.2: exact solve gives K = 0.00402, A = 0.314 V, E0 = 3.419 V.
    p = tremblay_params_from_datasheet(3.7, 3.4, 3.22, 2.3, 2.07, 0.23, 0.01, 2.3, 30.0)
    assert p.k_v_per_ah == pytest.approx(0.00402, rel=3e-3)
    assert p.a_v == pytest.approx(0.314, abs=1e-3)
    assert p.e0_v == pytest.approx(3.419, abs=1e-3)
    e0, k, a, b = _solve_3_points(3.7, 3.4, 3.22, 2.3, 2.07, 0.23, 0.01, 2.3)
    assert (p.e0_v, p.k_v_per_ah, p.a_v, p.b_per_ah) == pytest.approx((e0, k, a, b), rel=1e-10)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((122.2, 106.0, 105.0, 304.0, 255.0, 260.0, 0.07, 160.0), "q_exp_ah < q_nom_ah"),
        ((122.2, 106.0, 105.0, 270.0, 275.0, 260.0, 0.07, 160.0), "q_nom_ah < q_ah"),
        ((122.2, 104.0, 105.0, 304.0, 275.0, 260.0, 0.07, 160.0), "v_exp_v > v_nom_v"),
        ((105.5, 106.0, 105.0, 304.0, 275.0, 260.0, 0.07, 160.0), "v_full_v > v_exp_v"),
        ((122.2, 106.0, 105.0, 304.0, 275.0, 260.0, 0.0, 160.0), "r_ohm"),
        ((122.2, 106.0, 105.0, 304.0, 275.0, 260.0, 0.07, -1.0), "i_nom_a"),
        ((122.2, 106.0, 105.9, 304.0, 300.0, 260.0, 0.07, 160.0), "K = .* <= 0"),
        ((122.2, 106.0, 105.0, 304.0, 262.0, 260.0, 0.07, 160.0), "A = .* < 0"),
    ],
)
def test_datasheet_rejects_bad_points(args: tuple[float, ...], match: str) -> None:
    with pytest.raises(TwinInputError, match=match):
        tremblay_params_from_datasheet(*args, tau_s=10.0)


def test_datasheet_reproduction_at_nominal_current() -> None:
    """Acceptance: constant discharge at i_n with i* settled reproduces V_full, V_exp, V_nom (0.5 %)."""
    ds = GMTA_E1_DATASHEET
    i_n, dt = ds["i_nom_a"], 0.5
    n = int(round(ds["q_nom_ah"] * 3600.0 / (i_n * dt))) + 2
    # Forward model: request each step the power that draws exactly i_n at the step's E.
    state = BatteryState(it_ah=0.0, i_filt_a=i_n)
    its, volts, currents, powers = [], [], [], []
    for _ in range(n):
        e = open_circuit_voltage_v(state.it_ah, state.i_filt_a, P)
        power = (e - P.r_ohm * i_n) * i_n
        its.append(state.it_ah)
        i, v, _, _, flags = battery_step(state, power, dt, P, GMTA_E1_LIMITS)
        assert not any(flags[1:]) and flags.feasible
        volts.append(v)
        currents.append(i)
        powers.append(power)
    its_a, volts_a = np.array(its), np.array(volts)
    np.testing.assert_allclose(currents, i_n, rtol=1e-9)
    np.testing.assert_allclose(state.i_filt_a, i_n, rtol=1e-12)  # the filter stays settled
    # Vectorised model on the same power profile, filtered current started at i_n.
    res = simulate_power_profile(np.array(powers), dt, P, GMTA_E1_LIMITS, soc0=1.0, n_iter=8, i_filt0_a=i_n)
    np.testing.assert_allclose(res["current_a"], i_n, rtol=1e-6)
    for it_point, v_point in ((0.0, ds["v_full_v"]), (ds["q_exp_ah"], ds["v_exp_v"]), (ds["q_nom_ah"], ds["v_nom_v"])):
        v_step = float(np.interp(it_point, its_a, volts_a))
        v_vec = float(np.interp(it_point, res["it_ah"], res["voltage_v"]))
        assert v_step == pytest.approx(v_point, rel=5e-3), it_point
        assert v_vec == pytest.approx(v_point, rel=5e-3), it_point
        # The exact fit actually gives far better than the 0.5 % criterion.
        assert v_step == pytest.approx(v_point, rel=1e-6), it_point


def test_params_validation() -> None:
    with pytest.raises(TwinInputError, match="r_ohm"):
        TremblayParams(118.0, 5e-4, 15.0, 0.01, 304.0, 0.0, 10.0)
    with pytest.raises(TwinInputError, match="soc_min"):
        BatteryLimits(soc_min=0.5, soc_max=0.4)
    with pytest.raises(TwinInputError, match="v_min_v"):
        BatteryLimits(v_min_v=140.0)


# ------------------------------------------------------------------------------ voltages
def test_open_circuit_voltage_branches_by_hand() -> None:
    e0, k, a, b, q = P.e0_v, P.k_v_per_ah, P.a_v, P.b_per_ah, P.q_ah
    for it, i_f in ((0.0, 160.0), (50.0, 80.0), (120.0, -150.0), (3.0, -200.0), (290.0, 0.0)):
        if i_f >= 0.0:  # eq. (9)
            expected = e0 - k * q / (q - it) * i_f - k * q / (q - it) * it + a * math.exp(-b * it)
        else:  # eq. (10)
            expected = e0 - k * q / (it + 0.1 * q) * i_f - k * q / (q - it) * it + a * math.exp(-b * it)
        got = open_circuit_voltage_v(it, i_f, P)
        assert isinstance(got, float)
        assert got == pytest.approx(expected, rel=1e-13)
        assert terminal_voltage_v(it, i_f, 42.0, P) == pytest.approx(expected - P.r_ohm * 42.0, rel=1e-13)
    # Elementwise branch choice on arrays, and continuity at i* = 0.
    its = np.array([10.0, 10.0, 10.0])
    got = open_circuit_voltage_v(its, np.array([-1e-9, 0.0, 1e-9]), P)
    np.testing.assert_allclose(got, open_circuit_voltage_v(10.0, 0.0, P), rtol=1e-12)
    # Rest voltage at full charge is E0 + A (133.5 V for the van).
    assert open_circuit_voltage_v(0.0, 0.0, P) == pytest.approx(e0 + a, rel=1e-14)


def test_open_circuit_voltage_depleted_guard() -> None:
    with np.errstate(all="raise"):
        got = open_circuit_voltage_v(np.array([P.q_ah, P.q_ah + 5.0, P.q_ah - 1e-9, 100.0]), 50.0, P)
    assert got[0] == 0.0 and got[1] == 0.0 and got[2] == 0.0  # floored at 0 V near/after empty
    assert got[3] > 100.0
    assert open_circuit_voltage_v(P.q_ah, -10.0, P) == 0.0


def test_current_from_power_roundtrip_and_infeasible() -> None:
    rng = np.random.default_rng(3)
    e = rng.uniform(90.0, 135.0, 2000)
    p_max = e**2 / (4.0 * P.r_ohm)
    power = rng.uniform(-0.9, 0.9, 2000) * p_max
    current, feasible = current_from_power_a(power, e, P.r_ohm)
    assert feasible.all()
    np.testing.assert_allclose((e - P.r_ohm * current) * current, power, rtol=1e-9, atol=1e-9)
    assert np.all(np.sign(current) == np.sign(power))
    assert np.all(np.abs(current) <= e / (2.0 * P.r_ohm))  # the smaller-magnitude root
    # Small powers: no cancellation (i ~ P / E).
    i_small, _ = current_from_power_a(1e-3, 120.0, P.r_ohm)
    assert i_small == pytest.approx(1e-3 / 120.0, rel=1e-9)
    # Above the maximum power: flagged, maximum-power current E / (2 R).
    i_bad, ok = current_from_power_a(np.array([1.01, 2.0]) * 120.0**2 / (4 * P.r_ohm), 120.0, P.r_ohm)
    assert not ok.any()
    np.testing.assert_allclose(i_bad, 120.0 / (2 * P.r_ohm), rtol=1e-15)
    i_s, ok_s = current_from_power_a(-5000.0, 120.0, P.r_ohm)
    assert isinstance(i_s, float) and ok_s is True and i_s < 0.0


# ------------------------------------------------------------------------------ filter
def _lag_reference(x: np.ndarray, dt_s: np.ndarray | float, tau_s: float, y0: np.ndarray | float) -> np.ndarray:
    x2 = np.atleast_2d(x)
    y0s = np.broadcast_to(np.asarray(y0, dtype=float), x2.shape[:1])
    dts = np.broadcast_to(np.asarray(dt_s, dtype=float), x2.shape[-1:])
    out = np.empty_like(x2)
    for r in range(x2.shape[0]):
        y = float(y0s[r])
        for k in range(x2.shape[1]):
            y = lag_step(y, float(x2[r, k]), 1.0 - math.exp(-float(dts[k]) / tau_s))
            out[r, k] = y
    return out.reshape(np.shape(x))


@pytest.mark.parametrize(
    ("dt_s", "tau_s", "n"),
    [(1.0, 10.0, 1800), (0.1, 10.0, 1800), (1.0, 0.3, 700), (60.0, 1.0, 40), (3.7, 10.0, 997), (1.0, 10.0, 1)],
)
def test_first_order_lag_matches_loop(dt_s: float, tau_s: float, n: int) -> None:
    rng = np.random.default_rng(int(n + 10 * dt_s))
    x2 = rng.normal(20.0, 100.0, (3, n))
    y0 = rng.normal(0.0, 50.0, 3)
    for x, start in ((x2[0], 7.0), (x2, y0)):
        got = first_order_lag(x, dt_s, tau_s, start)
        ref = _lag_reference(x, dt_s, tau_s, start)
        assert got.shape == x.shape
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    dts = rng.uniform(0.05, 2.0 * dt_s, n)  # variable steps
    got = first_order_lag(x2, dts, tau_s, y0)
    ref = _lag_reference(x2, dts, tau_s, y0)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


def test_filter_alpha_and_lag_edge_cases() -> None:
    assert filter_alpha(1.0, 10.0) == pytest.approx(1.0 - math.exp(-0.1), rel=1e-15)
    assert filter_alpha(1.0, 0.0) == 1.0
    x = np.arange(5.0)
    np.testing.assert_array_equal(first_order_lag(x, 1.0, 0.0), x)  # tau = 0: no filter
    np.testing.assert_allclose(first_order_lag(np.full(4000, 3.0), 1.0, 10.0, 3.0), 3.0, rtol=1e-13)
    with pytest.raises(TwinInputError):
        first_order_lag(x, -1.0, 10.0)


# ------------------------------------------------------------------------------ profiles
def test_soc_and_coulomb_count() -> None:
    power = np.concatenate([np.full(600, 10e3), np.full(300, -8e3), np.full(100, 0.0)])
    dt = np.concatenate([np.full(500, 1.0), np.full(500, 0.5)])  # variable steps
    res = simulate_power_profile(power, dt, P, GMTA_E1_LIMITS, soc0=0.6, n_iter=5)
    soc = np.append(res["soc"], res["soc_final"])
    d_soc = np.diff(soc)
    assert np.all(d_soc[:600] < 0.0) and np.all(d_soc[600:900] > 0.0) and np.all(d_soc[900:] == 0.0)
    # Coulomb count by hand: it_n = it_0 + sum_{k<n} i_k dt_k / 3600.
    it_hand, acc = [], 0.4 * P.q_ah
    for i_k, dt_k in zip(res["current_a"].tolist(), dt.tolist()):
        it_hand.append(acc)
        acc += i_k * dt_k / 3600.0
    np.testing.assert_allclose(res["it_ah"], it_hand, rtol=1e-12)
    assert float(res["it_final_ah"]) == pytest.approx(acc, rel=1e-12)
    np.testing.assert_allclose(res["soc"], 1.0 - np.array(it_hand) / P.q_ah, rtol=1e-12)
    # No limit bound: the requested power is delivered, and the energy identity holds.
    assert not (res["over_current"].any() or res["under_voltage"].any() or res["over_voltage"].any())
    np.testing.assert_allclose(res["terminal_power_w"], power, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(res["internal_power_w"], res["terminal_power_w"] + res["loss_w"])
    np.testing.assert_allclose(res["internal_power_w"], res["e_v"] * res["current_a"], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(res["loss_w"], P.r_ohm * res["current_a"] ** 2, rtol=1e-14)
    np.testing.assert_array_equal(res["charge_accepted_fraction"], 1.0)
    # The filtered current is the lag of the current, shifted to the start of each sample.
    lag = _lag_reference(res["current_a"], dt, P.tau_s, 0.0)
    np.testing.assert_allclose(res["i_filt_a"][1:], lag[:-1], rtol=1e-11, atol=1e-9)
    # Sequential model, same profile.
    seq = _run_steps(power, dt, 0.6, GMTA_E1_LIMITS)
    np.testing.assert_allclose(res["it_ah"], seq["it"], rtol=1e-9)


@pytest.mark.parametrize("soc0", [1.0, 0.9, 0.5])
def test_step_and_vectorised_models_agree_on_wltc(soc0: float) -> None:
    power = _wltc3b_power_w()
    seq = _run_steps(power, 1.0, soc0, GMTA_E1_LIMITS)
    res = simulate_power_profile(power, 1.0, P, GMTA_E1_LIMITS, soc0=soc0, n_iter=5)
    np.testing.assert_allclose(res["it_ah"], seq["it"], rtol=1e-6, atol=1e-6 * P.q_ah)
    np.testing.assert_allclose(res["voltage_v"], seq["v"], rtol=1e-6)
    np.testing.assert_allclose(res["current_a"], seq["i"], rtol=0, atol=1e-5 * np.abs(seq["i"]).max())
    np.testing.assert_allclose(res["i_filt_a"], seq["ifilt"], rtol=0, atol=1e-5 * np.abs(seq["ifilt"]).max())
    np.testing.assert_allclose(float(res["it_final_ah"]), float(seq["it_final"]), rtol=1e-7)
    np.testing.assert_array_equal(res["over_voltage"], seq["ov"])
    if soc0 == 1.0:
        # Regeneration right after a full charge: refused by the 130 V limit (E0 + A = 133.5 V).
        assert res["over_voltage"].sum() > 100
    # Convergence of the fixed-point iteration towards the sequential solution.
    tight = simulate_power_profile(power, 1.0, P, GMTA_E1_LIMITS, soc0=soc0, n_iter=8)
    assert float(tight["last_change_rel"]) < 1e-9
    np.testing.assert_allclose(tight["voltage_v"], seq["v"], rtol=1e-11)
    np.testing.assert_allclose(tight["it_ah"], seq["it"], rtol=1e-11, atol=1e-11 * P.q_ah)
    default = simulate_power_profile(power, 1.0, P, GMTA_E1_LIMITS, soc0=soc0)  # n_iter = 3
    assert float(default["last_change_rel"]) < 1e-2
    np.testing.assert_allclose(default["voltage_v"], seq["v"], rtol=1e-4)


def test_batch_rows_equal_single_runs() -> None:
    base = _wltc3b_power_w()
    rng = np.random.default_rng(5)
    scales = rng.uniform(0.6, 1.3, 40)  # 1.3: some samples above the current / power limits
    socs = rng.uniform(0.5, 1.0, 40)
    batch = simulate_power_profile(base[None, :] * scales[:, None], 1.0, P, GMTA_E1_LIMITS, socs)
    assert batch["current_a"].shape == (40, base.size) and batch["last_change_rel"].shape == (40,)
    assert batch["over_current"].any() and not batch["feasible"].all()
    for row in (0, 17, 39):
        single = simulate_power_profile(base * scales[row], 1.0, P, GMTA_E1_LIMITS, float(socs[row]))
        for key in ("current_a", "voltage_v", "it_ah", "i_filt_a", "charge_accepted_fraction"):
            np.testing.assert_allclose(batch[key][row], single[key], rtol=1e-13, atol=1e-12, err_msg=key)
        for key in ("feasible", "over_current", "over_voltage", "under_voltage", "soc_limit"):
            np.testing.assert_array_equal(batch[key][row], single[key], err_msg=key)


def test_limits_bind_as_in_step_model() -> None:
    # Over-current, infeasible power, under-voltage near empty; both models agree.
    power = np.concatenate([np.full(50, 60e3), np.full(50, -40e3), np.full(3000, 30e3)])
    seq = _run_steps(power, 1.0, 0.12, GMTA_E1_LIMITS)
    res = simulate_power_profile(power, 1.0, P, GMTA_E1_LIMITS, soc0=0.12, n_iter=6)
    assert res["over_current"][:50].all() and not res["feasible"][:50].any()
    assert res["under_voltage"].any()
    np.testing.assert_array_equal(res["over_current"], seq["oc"])
    np.testing.assert_array_equal(res["under_voltage"], seq["uv"])
    assert res["voltage_v"].min() >= GMTA_E1_LIMITS.v_min_v - 1e-9
    assert np.abs(res["current_a"]).max() <= GMTA_E1_LIMITS.i_discharge_max_a + 1e-9
    np.testing.assert_allclose(res["it_ah"], seq["it"], rtol=1e-6)
    np.testing.assert_allclose(res["voltage_v"], seq["v"], rtol=1e-6)
    # Charge current limit: -40 kW at about 100 V asks for ~ -330 A; accepted share < 1.
    assert res["over_current"][50:100].all()
    frac = res["charge_accepted_fraction"][50:100]
    np.testing.assert_allclose(frac, res["terminal_power_w"][50:100] / power[50:100], rtol=1e-12)
    assert np.all((frac > 0.0) & (frac < 1.0))


def test_cutoff_rows_are_finished_by_the_step_model() -> None:
    # Near empty the cut-off voltage binds and E(it) is too steep for the iteration: with the
    # default 3 passes the row is finished sequentially and equals the step model.
    power = np.concatenate([np.full(50, 60e3), np.full(50, -40e3), np.full(3000, 30e3)])
    seq = _run_steps(power, 1.0, 0.12, GMTA_E1_LIMITS)
    res = simulate_power_profile(np.stack([power, 0.1 * power]), 1.0, P, GMTA_E1_LIMITS, soc0=0.12)
    assert res["sequential_from"][0] < power.size and res["sequential_from"][1] == power.size
    np.testing.assert_allclose(res["voltage_v"][0], seq["v"], rtol=1e-9)
    np.testing.assert_allclose(res["it_ah"][0], seq["it"], rtol=1e-9)
    np.testing.assert_array_equal(res["under_voltage"][0], seq["uv"])
    assert res["under_voltage"][0, -1] and res["current_a"][0, -1] < 1e-6
    assert float(res["last_change_rel"][0]) < 1e-2


def test_segments_chain_like_one_profile() -> None:
    power = _wltc3b_power_w()
    whole = simulate_power_profile(np.concatenate([power, power]), 1.0, P, GMTA_E1_LIMITS, 0.9, n_iter=8)
    first = simulate_power_profile(power, 1.0, P, GMTA_E1_LIMITS, 0.9, n_iter=8)
    second = simulate_power_profile(power, 1.0, P, GMTA_E1_LIMITS, first["soc_final"], n_iter=8,
                                    i_filt0_a=first["i_filt_final_a"])
    chained = np.concatenate([first["voltage_v"], second["voltage_v"]])
    np.testing.assert_allclose(chained, whole["voltage_v"], rtol=1e-11)
    assert float(second["soc_final"]) == pytest.approx(float(whole["soc_final"]), abs=1e-12)


def test_charge_acceptance_at_full_soc() -> None:
    # Starting full, a charging pulse is rejected entirely (and SOC stays exactly 1).
    power = np.concatenate([np.full(60, -10e3), np.full(20, 0.0)])
    res = simulate_power_profile(power, 1.0, P, LIMITS_SOC_ONLY, soc0=1.0)
    np.testing.assert_array_equal(res["current_a"][:60], 0.0)
    np.testing.assert_array_equal(res["charge_accepted_fraction"][:60], 0.0)
    np.testing.assert_array_equal(res["charge_accepted_fraction"][60:], 1.0)
    assert res["soc_limit"][:60].all() and res["soc"].max() == 1.0 and float(res["soc_final"]) == 1.0
    state = BatteryState.from_soc(1.0, P)
    i, _, _, _, flags = battery_step(state, -10e3, 1.0, P, LIMITS_SOC_ONLY)
    assert i == 0.0 and flags.soc_limit and state.it_ah == 0.0
    # With the project's 130 V limit the over-voltage limit refuses it first.
    res130 = simulate_power_profile(power, 1.0, P, GMTA_E1_LIMITS, soc0=1.0)
    assert res130["over_voltage"][:60].all()
    np.testing.assert_array_equal(res130["charge_accepted_fraction"][:60], 0.0)


def test_charge_accepted_until_full_then_refused() -> None:
    power = np.concatenate([np.full(300, 20e3), np.full(600, -15e3)])
    res = simulate_power_profile(power, 1.0, P, LIMITS_SOC_ONLY, soc0=1.0, n_iter=5)
    soc_all = np.append(res["soc"], res["soc_final"])
    assert soc_all.max() <= 1.0 + 1e-9
    assert float(res["soc_final"]) == pytest.approx(1.0, abs=1e-12)
    frac = res["charge_accepted_fraction"][300:]
    full_at = int(np.argmax(frac < 1.0))  # first sample that is not fully accepted
    assert 200 < full_at < 550
    np.testing.assert_array_equal(frac[:full_at], 1.0)
    assert 0.0 < frac[full_at] < 1.0  # the sample that tops the pack up
    np.testing.assert_array_equal(frac[full_at + 1:], 0.0)
    np.testing.assert_array_equal(res["current_a"][300 + full_at + 1:], 0.0)
    # Charge returned equals charge drawn (by hand).
    drawn_ah = math.fsum(res["current_a"][:300].tolist()) / 3600.0
    returned_ah = -math.fsum(res["current_a"][300:].tolist()) / 3600.0
    assert returned_ah == pytest.approx(drawn_ah, rel=1e-9)
    # Same in the step model.
    seq = _run_steps(power, 1.0, 1.0, LIMITS_SOC_ONLY)
    assert float(seq["it_final"]) == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_array_equal(seq["soc"][300:], frac < 1.0)
    np.testing.assert_allclose(res["current_a"], seq["i"], atol=1e-6)


def test_soc_min_limit_on_both_sides() -> None:
    limits = BatteryLimits(v_max_v=200.0, soc_min=0.9)
    power = np.concatenate([np.full(400, 25e3), np.full(200, -20e3), np.full(400, 25e3)])
    res = simulate_power_profile(power, 1.0, P, limits, soc0=0.95, n_iter=6)
    seq = _run_steps(power, 1.0, 0.95, limits)
    soc_all = np.append(res["soc"], res["soc_final"])
    assert soc_all.min() >= 0.9 - 1e-12 and soc_all.max() <= 1.0 + 1e-12
    assert res["soc_limit"].any()
    np.testing.assert_array_equal(res["soc_limit"], seq["soc"])
    np.testing.assert_allclose(res["it_ah"], seq["it"], rtol=1e-9)


def test_bad_profile_inputs() -> None:
    with pytest.raises(TwinInputError, match="soc0"):
        simulate_power_profile(np.zeros(10), 1.0, P, GMTA_E1_LIMITS, soc0=1.2)
    with pytest.raises(TwinInputError, match="dt_s"):
        simulate_power_profile(np.zeros(10), np.ones(9), P, GMTA_E1_LIMITS, soc0=1.0)
    with pytest.raises(TwinInputError, match="n_iter"):
        simulate_power_profile(np.zeros(10), 1.0, P, GMTA_E1_LIMITS, soc0=1.0, n_iter=0)
    with pytest.raises(TwinInputError, match="finite"):
        simulate_power_profile(np.array([1.0, np.nan]), 1.0, P, GMTA_E1_LIMITS, soc0=1.0)


def test_module_imports_neither_mujoco_nor_pandas() -> None:
    code = "import sys, twin.physics.battery; sys.exit(int('mujoco' in sys.modules or 'pandas' in sys.modules))"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
