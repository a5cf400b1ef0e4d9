"""Unit tests for twin.backward.battery_solver: the pack over whole power profiles (backward model).

The solver must give what the step model (twin.physics.battery.battery_step) gives, sample by sample;
most tests compare the two on the shipped van's pack (models/van/params.yaml), other limits are
explicit overrides. Other expected values are hand calculations (Coulomb count, filter loop).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import twin
from twin.backward.battery_solver import first_order_lag, simulate_power_profile
from twin.config import apply_overrides
from twin.errors import TwinInputError
from twin.physics.battery import BatteryState, battery_step, filter_step, open_circuit_voltage_v
from twin.units import KPH_TO_MPS


@pytest.fixture(scope="module")
def soc_only(van_params):  # noqa: ANN001, ANN201
    """Limits with a high maximum voltage, to isolate the SOC logic from the over-voltage limit."""
    return apply_overrides(van_params, ["battery.max_voltage_v=200"]).battery


@pytest.fixture(scope="module")
def wltc_power_w(van_params) -> np.ndarray:  # noqa: ANN001
    """A WLTC-like battery power profile: the van's road load on WLTC class 3b, 1 s steps."""
    path = Path(twin.__file__).parent / "data" / "cycles" / "wltc_class3b.csv"
    data = np.genfromtxt(path, delimiter=",", names=True, usecols=(0, 1))
    v = data["speed_kmh"] * KPH_TO_MPS
    veh, env = van_params.vehicle, van_params.environment
    force_n = (veh.mass_kg * np.gradient(v) + veh.mass_kg * env.gravity_mps2 * veh.rolling_resistance_coef * (v > 0)
               + 0.5 * env.air_density_kg_m3 * veh.drag_coef * veh.frontal_area_m2 * v**2)
    wheel_w = force_n * v
    return np.where(wheel_w > 0.0, wheel_w / 0.85, wheel_w * 0.85)  # a plain 85 % drive efficiency


def _run_steps(power_w: np.ndarray, dt_s: np.ndarray | float, soc0: float, pack, limits,  # noqa: ANN001
               i_filt0_a: float = 0.0) -> dict[str, np.ndarray]:
    """The step model over a profile, recording the start-of-step state."""
    state = BatteryState.from_soc(soc0, pack, i_filt_a=i_filt0_a)
    dts = np.broadcast_to(np.asarray(dt_s, dtype=float), power_w.shape)
    rec: dict[str, list[float]] = {k: [] for k in ("i", "v", "e", "loss", "it", "ifilt", "ov", "oc", "uv", "soc")}
    for pk, dk in zip(power_w.tolist(), dts.tolist()):
        rec["it"].append(state.it_ah)
        rec["ifilt"].append(state.i_filt_a)
        i, v, e, loss, flags = battery_step(state, pk, dk, pack, limits)
        for key, val in (("i", i), ("v", v), ("e", e), ("loss", loss), ("ov", flags.over_voltage),
                         ("oc", flags.over_current), ("uv", flags.under_voltage), ("soc", flags.soc_limit)):
            rec[key].append(val)
    out = {k: np.array(v) for k, v in rec.items()}
    out["it_final"] = np.array(state.it_ah)
    return out


# ------------------------------------------------------------------------------ filter
def _lag_reference(x: np.ndarray, dt_s: np.ndarray | float, tau_s: float, y0: np.ndarray | float) -> np.ndarray:
    x2 = np.atleast_2d(x)
    y0s = np.broadcast_to(np.asarray(y0, dtype=float), x2.shape[:1])
    dts = np.broadcast_to(np.asarray(dt_s, dtype=float), x2.shape[-1:])
    out = np.empty_like(x2)
    for r in range(x2.shape[0]):
        y = float(y0s[r])
        for k in range(x2.shape[1]):
            y = y + (1.0 - math.exp(-float(dts[k]) / tau_s)) * (float(x2[r, k]) - y)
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


def test_first_order_lag_is_the_filter_step_equation() -> None:
    rng = np.random.default_rng(11)
    x = rng.normal(0.0, 100.0, 500)
    dts = rng.uniform(0.01, 3.0, 500)
    y, ref = 5.0, []
    for xk, dk in zip(x.tolist(), dts.tolist()):
        y = filter_step(y, xk, dk, 10.0)
        ref.append(y)
    np.testing.assert_allclose(first_order_lag(x, dts, 10.0, 5.0), ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize(("n", "tau_s"), [(1800, 10.0), (5000, 10.0), (1800, 3.0)])
def test_first_order_lag_start_value_decays_exactly(n: int, tau_s: float) -> None:
    """With no input the output is the start value's decay, y_k = y0 e^-((k + 1) dt / tau): in one block
    (the start term joins the cumulative sum at the first sample) and across several (n dt / tau > 200)."""
    y0 = np.array([7.5e3, -2.0, 0.0])
    got = first_order_lag(np.zeros((3, n)), 1.0, tau_s, y0)
    ref = y0[:, None] * np.exp(-np.arange(1, n + 1) / tau_s)[None, :]
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-300)
    # the same with an input: linear in (x, y0)
    x = np.random.default_rng(n).normal(0.0, 100.0, (3, n))
    np.testing.assert_allclose(first_order_lag(x, 1.0, tau_s, y0), first_order_lag(x, 1.0, tau_s, 0.0) + ref,
                               rtol=1e-11, atol=1e-11 * np.abs(ref).max())


def test_first_order_lag_edge_cases() -> None:
    x = np.arange(5.0)
    np.testing.assert_array_equal(first_order_lag(x, 1.0, 0.0), x)  # tau = 0: no filter
    np.testing.assert_allclose(first_order_lag(np.full(4000, 3.0), 1.0, 10.0, 3.0), 3.0, rtol=1e-13)
    with pytest.raises(TwinInputError):
        first_order_lag(x, -1.0, 10.0)


# ------------------------------------------------------------------------------ profiles
def test_datasheet_reproduction_at_nominal_current(pack, limits) -> None:  # noqa: ANN001
    """Acceptance: constant discharge at i_n with i* settled reproduces V_full, V_exp, V_nom (0.5 %)."""
    ds = limits  # the datasheet points of the pack's parameter section
    i_n, dt = ds.nominal_current_a, 0.5
    n = int(round(ds.nominal_capacity_ah * 3600.0 / (i_n * dt))) + 2
    # Forward model: request each step the power that draws exactly i_n at the step's E.
    state = BatteryState(it_ah=0.0, i_filt_a=i_n)
    its, volts, currents, powers = [], [], [], []
    for _ in range(n):
        e = open_circuit_voltage_v(state.it_ah, state.i_filt_a, pack)
        power = (e - pack.r_ohm * i_n) * i_n
        its.append(state.it_ah)
        i, v, _, _, flags = battery_step(state, power, dt, pack, limits)
        assert not any(flags[1:]) and flags.feasible
        volts.append(v)
        currents.append(i)
        powers.append(power)
    its_a, volts_a = np.array(its), np.array(volts)
    np.testing.assert_allclose(currents, i_n, rtol=1e-9)
    np.testing.assert_allclose(state.i_filt_a, i_n, rtol=1e-12)  # the filter stays settled
    # Vectorised model on the same power profile, filtered current started at i_n.
    res = simulate_power_profile(np.array(powers), dt, pack, limits, soc0=1.0, n_iter=8, i_filt0_a=i_n)
    np.testing.assert_allclose(res["current_a"], i_n, rtol=1e-6)
    for it_point, v_point in ((0.0, ds.full_voltage_v), (ds.exponential_capacity_ah, ds.exponential_voltage_v),
                              (ds.nominal_capacity_ah, ds.nominal_voltage_v)):
        v_step = float(np.interp(it_point, its_a, volts_a))
        v_vec = float(np.interp(it_point, res["it_ah"], res["voltage_v"]))
        assert v_step == pytest.approx(v_point, rel=5e-3), it_point
        assert v_vec == pytest.approx(v_point, rel=5e-3), it_point
        # The exact fit actually gives far better than the 0.5 % criterion.
        assert v_step == pytest.approx(v_point, rel=1e-6), it_point


def test_soc_and_coulomb_count(pack, limits) -> None:  # noqa: ANN001
    power = np.concatenate([np.full(600, 10e3), np.full(300, -8e3), np.full(100, 0.0)])
    dt = np.concatenate([np.full(500, 1.0), np.full(500, 0.5)])  # variable steps
    res = simulate_power_profile(power, dt, pack, limits, soc0=0.6, n_iter=5)
    soc = np.append(res["soc"], res["soc_final"])
    d_soc = np.diff(soc)
    assert np.all(d_soc[:600] < 0.0) and np.all(d_soc[600:900] > 0.0) and np.all(d_soc[900:] == 0.0)
    # Coulomb count by hand: it_n = it_0 + sum_{k<n} i_k dt_k / 3600.
    it_hand, acc = [], 0.4 * pack.q_ah
    for i_k, dt_k in zip(res["current_a"].tolist(), dt.tolist()):
        it_hand.append(acc)
        acc += i_k * dt_k / 3600.0
    np.testing.assert_allclose(res["it_ah"], it_hand, rtol=1e-12)
    assert float(res["it_final_ah"]) == pytest.approx(acc, rel=1e-12)
    np.testing.assert_allclose(res["soc"], 1.0 - np.array(it_hand) / pack.q_ah, rtol=1e-12)
    # No limit bound: the requested power is delivered, and the energy identity holds.
    assert not (res["over_current"].any() or res["under_voltage"].any() or res["over_voltage"].any())
    np.testing.assert_allclose(res["terminal_power_w"], power, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(res["internal_power_w"], res["terminal_power_w"] + res["loss_w"])
    np.testing.assert_allclose(res["internal_power_w"], res["e_v"] * res["current_a"], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(res["loss_w"], pack.r_ohm * res["current_a"] ** 2, rtol=1e-14)
    np.testing.assert_array_equal(res["charge_accepted_fraction"], 1.0)
    # The filtered current is the lag of the current, shifted to the start of each sample.
    lag = _lag_reference(res["current_a"], dt, pack.tau_s, 0.0)
    np.testing.assert_allclose(res["i_filt_a"][1:], lag[:-1], rtol=1e-11, atol=1e-9)
    # Sequential model, same profile.
    seq = _run_steps(power, dt, 0.6, pack, limits)
    np.testing.assert_allclose(res["it_ah"], seq["it"], rtol=1e-9)


@pytest.mark.parametrize("soc0", [1.0, 0.9, 0.5])
def test_step_and_vectorised_models_agree_on_wltc(pack, limits, wltc_power_w, soc0: float) -> None:  # noqa: ANN001
    power = wltc_power_w
    seq = _run_steps(power, 1.0, soc0, pack, limits)
    res = simulate_power_profile(power, 1.0, pack, limits, soc0=soc0, n_iter=5)
    np.testing.assert_allclose(res["it_ah"], seq["it"], rtol=1e-6, atol=1e-6 * pack.q_ah)
    np.testing.assert_allclose(res["voltage_v"], seq["v"], rtol=1e-6)
    np.testing.assert_allclose(res["current_a"], seq["i"], rtol=0, atol=1e-5 * np.abs(seq["i"]).max())
    np.testing.assert_allclose(res["i_filt_a"], seq["ifilt"], rtol=0, atol=1e-5 * np.abs(seq["ifilt"]).max())
    np.testing.assert_allclose(float(res["it_final_ah"]), float(seq["it_final"]), rtol=1e-7)
    np.testing.assert_array_equal(res["over_voltage"], seq["ov"])
    if soc0 == 1.0:
        # Regeneration near full charge: the maximum voltage binds, and holds V there exactly.
        ov = res["over_voltage"]
        assert ov.sum() > 10
        np.testing.assert_allclose(res["voltage_v"][ov], limits.max_voltage_v, rtol=1e-12)
    # Convergence of the fixed-point iteration towards the sequential solution.
    tight = simulate_power_profile(power, 1.0, pack, limits, soc0=soc0, n_iter=8)
    assert float(tight["last_change_rel"]) < 1e-9
    np.testing.assert_allclose(tight["voltage_v"], seq["v"], rtol=1e-11)
    np.testing.assert_allclose(tight["it_ah"], seq["it"], rtol=1e-11, atol=1e-11 * pack.q_ah)
    default = simulate_power_profile(power, 1.0, pack, limits, soc0=soc0)  # n_iter = 3
    assert float(default["last_change_rel"]) < 1e-2
    np.testing.assert_allclose(default["voltage_v"], seq["v"], rtol=1e-4)


def test_batch_rows_equal_single_runs(pack, limits, wltc_power_w) -> None:  # noqa: ANN001
    base = wltc_power_w
    rng = np.random.default_rng(5)
    scales = rng.uniform(0.6, 1.3, 40)  # 1.3: some samples above the current / power limits
    socs = rng.uniform(0.5, 1.0, 40)
    batch = simulate_power_profile(base[None, :] * scales[:, None], 1.0, pack, limits, socs)
    assert batch["current_a"].shape == (40, base.size) and batch["last_change_rel"].shape == (40,)
    assert batch["over_current"].any() and not batch["feasible"].all()
    for row in (0, 17, 39):
        single = simulate_power_profile(base * scales[row], 1.0, pack, limits, float(socs[row]))
        for key in ("current_a", "voltage_v", "it_ah", "i_filt_a", "charge_accepted_fraction"):
            np.testing.assert_allclose(batch[key][row], single[key], rtol=1e-13, atol=1e-12, err_msg=key)
        for key in ("feasible", "over_current", "over_voltage", "under_voltage", "soc_limit"):
            np.testing.assert_array_equal(batch[key][row], single[key], err_msg=key)


def test_limits_bind_as_in_step_model(pack, limits) -> None:  # noqa: ANN001
    # Over-current, infeasible power, under-voltage near empty; both models agree.
    power = np.concatenate([np.full(50, 60e3), np.full(50, -40e3), np.full(3000, 30e3)])
    seq = _run_steps(power, 1.0, 0.12, pack, limits)
    res = simulate_power_profile(power, 1.0, pack, limits, soc0=0.12, n_iter=6)
    assert res["over_current"][:50].all() and not res["feasible"][:50].any()
    assert res["under_voltage"].any()
    np.testing.assert_array_equal(res["over_current"], seq["oc"])
    np.testing.assert_array_equal(res["under_voltage"], seq["uv"])
    assert res["voltage_v"].min() >= limits.min_voltage_v - 1e-9
    assert np.abs(res["current_a"]).max() <= limits.max_discharge_current_a + 1e-9
    np.testing.assert_allclose(res["it_ah"], seq["it"], rtol=1e-6)
    np.testing.assert_allclose(res["voltage_v"], seq["v"], rtol=1e-6)
    # Charge current limit: -40 kW at about 100 V asks for ~ -330 A; accepted share < 1.
    assert res["over_current"][50:100].all()
    frac = res["charge_accepted_fraction"][50:100]
    np.testing.assert_allclose(frac, res["terminal_power_w"][50:100] / power[50:100], rtol=1e-12)
    assert np.all((frac > 0.0) & (frac < 1.0))


def test_cutoff_rows_are_finished_by_the_step_model(pack, limits) -> None:  # noqa: ANN001
    # Near empty the cut-off voltage binds and E(it) is too steep for the iteration: with the
    # default 3 passes the row is finished sequentially and equals the step model.
    power = np.concatenate([np.full(50, 60e3), np.full(50, -40e3), np.full(3000, 30e3)])
    seq = _run_steps(power, 1.0, 0.12, pack, limits)
    res = simulate_power_profile(np.stack([power, 0.1 * power]), 1.0, pack, limits, soc0=0.12)
    assert res["sequential_from"][0] < power.size and res["sequential_from"][1] == power.size
    np.testing.assert_allclose(res["voltage_v"][0], seq["v"], rtol=1e-9)
    np.testing.assert_allclose(res["it_ah"][0], seq["it"], rtol=1e-9)
    np.testing.assert_array_equal(res["under_voltage"][0], seq["uv"])
    assert res["under_voltage"][0, -1] and res["current_a"][0, -1] < 1e-6
    assert float(res["last_change_rel"][0]) < 1e-2


def test_segments_chain_like_one_profile(pack, limits, wltc_power_w) -> None:  # noqa: ANN001
    power = wltc_power_w
    whole = simulate_power_profile(np.concatenate([power, power]), 1.0, pack, limits, 0.9, n_iter=8)
    first = simulate_power_profile(power, 1.0, pack, limits, 0.9, n_iter=8)
    second = simulate_power_profile(power, 1.0, pack, limits, first["soc_final"], n_iter=8,
                                    i_filt0_a=first["i_filt_final_a"])
    chained = np.concatenate([first["voltage_v"], second["voltage_v"]])
    np.testing.assert_allclose(chained, whole["voltage_v"], rtol=1e-11)
    assert float(second["soc_final"]) == pytest.approx(float(whole["soc_final"]), abs=1e-12)


def test_charge_acceptance_at_full_soc(pack, limits, van_params) -> None:  # noqa: ANN001
    # Starting full, a charging pulse is rejected entirely (and SOC stays exactly 1). On the shipped
    # van (maximum voltage above E0 + A) the SOC limit refuses it.
    power = np.concatenate([np.full(60, -10e3), np.full(20, 0.0)])
    res = simulate_power_profile(power, 1.0, pack, limits, soc0=1.0)
    assert not res["over_voltage"].any()
    np.testing.assert_array_equal(res["current_a"][:60], 0.0)
    np.testing.assert_array_equal(res["charge_accepted_fraction"][:60], 0.0)
    np.testing.assert_array_equal(res["charge_accepted_fraction"][60:], 1.0)
    assert res["soc_limit"][:60].all() and res["soc"].max() == 1.0 and float(res["soc_final"]) == 1.0
    state = BatteryState.from_soc(1.0, pack)
    i, _, _, _, flags = battery_step(state, -10e3, 1.0, pack, limits)
    assert i == 0.0 and flags.soc_limit and state.it_ah == 0.0
    # With a 130 V limit (below E0 + A) the over-voltage limit refuses it first.
    low = apply_overrides(van_params, ["battery.max_voltage_v=130"]).battery
    res130 = simulate_power_profile(power, 1.0, pack, low, soc0=1.0)
    assert res130["over_voltage"][:60].all()
    np.testing.assert_array_equal(res130["charge_accepted_fraction"][:60], 0.0)


def test_charge_accepted_until_full_then_refused(pack, soc_only) -> None:  # noqa: ANN001
    power = np.concatenate([np.full(300, 20e3), np.full(600, -15e3)])
    res = simulate_power_profile(power, 1.0, pack, soc_only, soc0=1.0, n_iter=5)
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
    seq = _run_steps(power, 1.0, 1.0, pack, soc_only)
    assert float(seq["it_final"]) == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_array_equal(seq["soc"][300:], frac < 1.0)
    np.testing.assert_allclose(res["current_a"], seq["i"], atol=1e-6)


def test_soc_min_limit_on_both_sides(pack, van_params) -> None:  # noqa: ANN001
    limits = apply_overrides(van_params, ["battery.max_voltage_v=200", "battery.soc_min=0.9"]).battery
    power = np.concatenate([np.full(400, 25e3), np.full(200, -20e3), np.full(400, 25e3)])
    res = simulate_power_profile(power, 1.0, pack, limits, soc0=0.95, n_iter=6)
    seq = _run_steps(power, 1.0, 0.95, pack, limits)
    soc_all = np.append(res["soc"], res["soc_final"])
    assert soc_all.min() >= 0.9 - 1e-12 and soc_all.max() <= 1.0 + 1e-12
    assert res["soc_limit"].any()
    np.testing.assert_array_equal(res["soc_limit"], seq["soc"])
    np.testing.assert_allclose(res["it_ah"], seq["it"], rtol=1e-9)


def test_bad_profile_inputs(pack, limits) -> None:  # noqa: ANN001
    with pytest.raises(TwinInputError, match="soc0"):
        simulate_power_profile(np.zeros(10), 1.0, pack, limits, soc0=1.2)
    with pytest.raises(TwinInputError, match="dt_s"):
        simulate_power_profile(np.zeros(10), np.ones(9), pack, limits, soc0=1.0)
    with pytest.raises(TwinInputError, match="n_iter"):
        simulate_power_profile(np.zeros(10), 1.0, pack, limits, soc0=1.0, n_iter=0)
    with pytest.raises(TwinInputError, match="finite"):
        simulate_power_profile(np.array([1.0, np.nan]), 1.0, pack, limits, soc0=1.0)


