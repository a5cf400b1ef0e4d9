"""Where the van cannot follow the trace: drive it at full power until it is back on the trace.

Three forms of one law (the full-power acceleration of the best or the prescribed gear): the exact
closed form on a level road (`repair_traces_exact`: F(u) - t is constant along a full-power run-up,
F the time to reach u from rest), and on graded roads the midpoint stepping, per row in plain floats
(`repair_trace`, a single run) or across many rows with numpy (`repair_traces`, a sweep); the tests
check the stepped forms against each other and all of them against hand-written RK4 loops.
"""

from __future__ import annotations

import numpy as np

from twin import gears as gearlib
from twin.components import Components
from twin.physics import road_load, vehicle
from twin.powertrain import wheel_force_available_n


TABLE_STEP_MPS = 0.1  # speed resolution of the full-power acceleration tables used by the trace repair [m/s]


def _net_force_tables(c: Components, ratio_scale: np.ndarray | float, v_max_mps: float,
                      gears: tuple[int, ...] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per gear the largest tractive force minus the level road load on the speed grid
    u_j = j TABLE_STEP_MPS up to v_max, and the equivalent mass of each gear: a = (table(u) - F_grade) / m_eq.

    `gears`: the gear numbers (0 = neutral), default all with neutral first. Shapes (k, len(gears), G) and
    (k, len(gears), 1) for k ratio scales (a scalar gives k = 1).
    """
    p = c.params
    scale = np.atleast_1d(np.asarray(ratio_scale, dtype=float))
    u = np.arange(0.0, v_max_mps + 2 * TABLE_STEP_MPS, TABLE_STEP_MPS)
    all_ratios = np.concatenate([[0.0], c.ratios])
    ratios = (all_ratios if gears is None else all_ratios[list(gears)])[None, :, None] * scale[:, None, None]
    table = wheel_force_available_n(p, u, ratios)
    table -= road_load.road_load_force_n(u, c.road)
    return table, vehicle.equivalent_mass_kg(p, ratios)


def _full_power_accel(c: Components, ratio_scale: np.ndarray, v_max_mps: float,
                      gears: tuple[int, ...] | None = None) -> np.ndarray:
    """Largest acceleration on a level road on the grid of `_net_force_tables`, per row (ratio scale, (k,)):
    in the best forward gear (`gears` None), shape (k, G), or in each of `gears`, shape (k, len, G)."""
    table, m_eq = _net_force_tables(c, ratio_scale, v_max_mps, tuple(range(1, c.n_gears + 1)) if gears is None
                                    else gears)
    table /= m_eq
    return table.max(axis=1) if gears is None else table


def _full_power_time_table(accel_mps2: np.ndarray, step_mps: float) -> np.ndarray:
    """Time to reach each grid speed u_j = j step from rest at full power [s], shape of `accel_mps2` (..., G).

    The acceleration is linear in u on each cell (as the tables interpolate it), so each cell's time is
    exact: the integral of du / (a0 + (a1 - a0) x / step) over the cell, step ln(a1/a0) / (a1 - a0). A cell
    whose end the van cannot reach (a <= 0 at either end: the top speed lies inside it or below) takes
    forever, and so does every speed above it.
    """
    a0, a1 = accel_mps2[..., :-1], accel_mps2[..., 1:]
    d = a1 - a0
    with np.errstate(divide="ignore", invalid="ignore"):
        cell = np.log(a1 / a0)
        cell *= step_mps
        cell /= d  # step ln(a1/a0) / (a1 - a0)
        np.copyto(cell, step_mps / a0, where=np.abs(d) <= 1e-9 * np.abs(a0))  # its limit on a flat cell
        stuck = a0 <= 0.0
        stuck |= a1 <= 0.0
    np.copyto(cell, np.inf, where=stuck)
    out = np.zeros(accel_mps2.shape)
    np.cumsum(cell, axis=-1, out=out[..., 1:])
    return out


def _time_at(f_tab: np.ndarray, acc: np.ndarray, step_mps: float, rows: np.ndarray, v: np.ndarray) -> np.ndarray:
    """F(v): the full-power time from rest to speed v (>= 0) in table `rows` of `f_tab`/`acc` (tables, G),
    exact inside the grid cell (the acceleration is linear there); inf above the top speed. `rows` and `v`
    broadcast together."""
    g_size = f_tab.shape[-1]
    j = np.minimum((v * (1.0 / step_mps)).astype(np.intp), g_size - 2)
    x = v - j * step_mps
    k = j + rows * g_size  # flat index of the cell's start
    a_flat = acc.reshape(-1)
    a0 = a_flat.take(k)
    slope = a_flat.take(k + 1) - a0
    slope *= 1.0 / step_mps
    with np.errstate(divide="ignore", invalid="ignore"):
        q = x / a0  # the time at the cell's starting acceleration
        z = slope * q
        d_f = np.log1p(z)
        d_f /= slope  # ln(1 + z) / slope
        np.copyto(d_f, q, where=np.abs(z) <= 1e-9)  # its limit x / a0 (also where slope = 0)
        past = z <= -1.0
        past |= a0 <= 0.0
    np.copyto(d_f, np.inf, where=past)  # at or past the speed where a reaches 0
    np.copyto(d_f, 0.0, where=x == 0.0)  # on a grid node
    d_f += f_tab.reshape(-1).take(k)
    return d_f


def _speed_at(f_tab: np.ndarray, acc: np.ndarray, step_mps: float, rows: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """F^-1(tau): the speed reached from rest after full-power time tau (finite), in table `rows` (1-D
    pairs); in a cell where the acceleration falls to 0 the speed tends to that cell's top speed."""
    n_tab, g_size = f_tab.shape
    if n_tab == 1:
        jj = np.searchsorted(f_tab[0], tau, side="right") - 1
    else:
        # every table in one sorted array: capped just above the largest tau (larger values are never
        # looked up) and table k offset by k (cap + 1), the tables stay apart and in order
        cap = float(tau.max()) + 1.0
        offset = np.arange(n_tab) * (cap + 1.0)
        flat = (np.minimum(f_tab, cap) + offset[:, None]).ravel()
        jj = np.searchsorted(flat, tau + offset[rows], side="right") - 1 - rows * g_size
    jj = np.minimum(np.maximum(jj, 0), g_size - 2)
    k = jj + rows * g_size
    a_flat = acc.reshape(-1)
    dtau = tau - f_tab.reshape(-1).take(k)
    b0 = a_flat.take(k)
    sl = (a_flat.take(k + 1) - b0) * (1.0 / step_mps)
    zz = sl * dtau
    tiny = np.abs(zz) <= 1e-9
    dx = np.where(tiny, b0 * dtau, b0 * np.expm1(zz) / np.where(tiny, 1.0, sl))
    return jj * step_mps + np.minimum(np.maximum(dx, 0.0), step_mps)


def repair_traces_exact(accel_mps2: np.ndarray, step_mps: float, time_s: np.ndarray, speed_mps: np.ndarray,
                        law: np.ndarray | None = None) -> np.ndarray | None:
    """The driven trace where the van cannot follow, on a level road, in closed form.

    Under one full-power law du/dt = a(u) (a table on the grid u_j = j step, linear in each cell) F(u) - t
    is constant, F the time to reach u from rest at full power (`_full_power_time_table`). Driving at
    full power from the first moment the trace asks for more, never faster than the trace, until back on
    it (the rule of `repair_trace`) is then psi = running minimum of phi = F(v_ref) - t, and the driven
    speed F^-1(psi + t), below the trace wherever psi < phi. The integration of each interval is exact.
    Where the law changes with time (`law`: the prescribed gear of each interval), the same holds in each
    run of intervals under one law, the driven speed carried from one run into the next.

    Args:
        accel_mps2: (k, G) full-power acceleration per row (final ratio) and grid speed, or (k, L, G) for
            L laws (e.g. one per gear, 0 = neutral).
        step_mps: grid step; time_s, speed_mps: reference samples (N+1).
        law: (N,) the law of each interval, for (k, L, G) tables.

    Returns:
        Driven speed samples (k, N+1), equal to the reference wherever the van follows it; None where the
        van would enter a run behind the trace under a law that cannot accelerate it there (neutral, or
        a gear above its top speed): the caller steps that trace instead.
    """
    acc = np.asarray(accel_mps2, dtype=float)
    if acc.ndim == 2:
        acc = acc[:, None, :]
    k_rows, n_laws, g_size = acc.shape
    acc = acc.reshape(k_rows * n_laws, g_size)
    f_tab = _full_power_time_table(acc, step_mps)
    t = np.asarray(time_s, dtype=float)
    v_ref = np.asarray(speed_mps, dtype=float)
    u = np.tile(v_ref, (k_rows, 1))
    base = (np.arange(k_rows) * n_laws)[:, None]  # table of law g for row k: k n_laws + g
    if n_laws == 1:  # one law all along: the closed form over the whole trace at once
        phi = _time_at(f_tab, acc, step_mps, base, v_ref) - t
        psi = np.minimum.accumulate(phi, axis=1)
        rr, cols = np.nonzero(psi < phi - 1e-9)
        if rr.size:
            u[rr, cols] = np.minimum(_speed_at(f_tab, acc, step_mps, rr, psi[rr, cols] + t[cols]), v_ref[cols])
        return u
    n = law.size
    edges = np.flatnonzero(np.diff(law)) + 1
    starts = np.concatenate([[0], edges]).astype(np.intp)
    ends = np.concatenate([edges, [n]]).astype(np.intp)
    # the runs in which some row cannot follow its law (phi rises across an interval)
    tab = base + law[None, :]
    rise = _time_at(f_tab, acc, step_mps, tab, v_ref[None, 1:]) - t[1:] \
        > _time_at(f_tab, acc, step_mps, tab, v_ref[None, :-1]) - t[:-1] + 1e-9
    trouble = np.logical_or.reduceat(rise.any(axis=0), starts)
    behind = np.zeros(k_rows, dtype=bool)
    b = 0
    n_runs = starts.size
    while b < n_runs:
        if not behind.any():
            nxt = np.flatnonzero(trouble[b:])
            if nxt.size == 0:
                break
            b += int(nxt[0])
        k0, k1 = int(starts[b]), int(ends[b])
        tab = base[:, 0] + int(law[k0])  # (k,)
        if behind.any() and np.any(acc[tab[behind], np.minimum((u[behind, k0] / step_mps).astype(np.intp),
                                                               g_size - 1)] <= 0.0):
            return None
        psi0 = _time_at(f_tab, acc, step_mps, tab, u[:, k0]) - t[k0]
        phi = _time_at(f_tab, acc, step_mps, tab[:, None], v_ref[None, k0 + 1:k1 + 1]) - t[k0 + 1:k1 + 1]
        psi = np.minimum(np.minimum.accumulate(phi, axis=1), psi0[:, None])
        late = psi < phi - 1e-9
        if late.any():
            rr, cc = np.nonzero(late)
            cols = cc + k0 + 1
            u[rr, cols] = np.minimum(_speed_at(f_tab, acc, step_mps, tab[rr], psi[rr, cc] + t[cols]), v_ref[cols])
        behind = late[:, -1]
        b += 1
    return u


def repair_trace(c: Components, strategy: gearlib.GearStrategy, time_s: np.ndarray, speed_mps: np.ndarray,
                 grade_force_n: np.ndarray, infeasible: np.ndarray, ratio_scale: float) -> np.ndarray:
    """The speed trace the van actually drives where it cannot follow the reference.

    As a dyno driver does (R83: full accelerator until back on the trace): from the first interval
    it cannot follow, the van accelerates as hard as its motor allows in the allowed gears (the
    prescribed one for 'nedc' / 'fixed:N', the best one otherwise), with a midpoint estimate of the
    acceleration over each interval, and never drives faster than the trace; once back on the trace
    it follows it again until the next infeasible interval. The largest acceleration at a speed comes
    from tables of the motor envelope and road load per gear (`_net_force_tables`, TABLE_STEP_MPS steps).
    Used where the law changes along the trace (prescribed NEDC gears, road grades); on a level road with a
    free gear choice `repair_traces_exact` gives the same rule in closed form (the midpoint estimate is
    within about 0.04 km/h of it on WLTC-3b).

    Args:
        c: component models; strategy: resolved gear strategy.
        time_s, speed_mps: reference samples (N+1).
        grade_force_n: grade force per interval (N).
        infeasible: per interval (N), on the reference.
        ratio_scale: multiplies the overall ratios (final-ratio sweeps).

    Returns:
        Achieved speed samples (N+1), equal to the reference wherever the van follows it.
    """
    bad = np.flatnonzero(infeasible).tolist()
    if not bad:
        return np.asarray(speed_mps, dtype=float)
    table, m_eq = _net_force_tables(c, ratio_scale, float(np.max(speed_mps)))
    table, m_eq = table[0], m_eq[0, :, 0]
    last = table.shape[-1] - 2
    v_ref = np.asarray(speed_mps, dtype=float).tolist()
    u = list(v_ref)
    n = len(v_ref) - 1
    dt = np.diff(time_s).tolist()
    fg = np.asarray(grade_force_n, dtype=float).tolist()
    law = strategy.repair_gears(time_s[:-1], np.diff(time_s))
    prescribed = law.tolist() if law is not None else None
    allowed = [(g,) for g in prescribed] if prescribed is not None else [tuple(range(1, c.n_gears + 1))] * n
    h = 1.0 / TABLE_STEP_MPS
    rows = table.tolist()
    inv_m = (1.0 / m_eq).tolist()

    def accel(x: float, k: int) -> float:
        j = min(int(x * h), last)
        f = x * h - j
        return max((rows[g][j] + f * (rows[g][j + 1] - rows[g][j]) - fg[k]) * inv_m[g] for g in allowed[k])

    k, nxt = bad[0], 0
    while k < n:
        u0 = u[k]
        if u0 >= v_ref[k] - 1e-9 and not infeasible[k]:
            while nxt < len(bad) and bad[nxt] <= k:  # back on the trace: jump to the next infeasible interval
                nxt += 1
            if nxt == len(bad):
                break
            k = bad[nxt]
            continue
        um = max(0.0, u0 + 0.5 * accel(u0, k) * dt[k])
        u[k + 1] = min(v_ref[k + 1], max(0.0, u0 + accel(um, k) * dt[k]))
        k += 1
    return np.asarray(u, dtype=float)


def repair_traces(c: Components, strategy: gearlib.GearStrategy, time_s: np.ndarray, speed_mps: np.ndarray,
                  grade_force_n: np.ndarray, infeasible: np.ndarray, ratio_scale: np.ndarray) -> np.ndarray:
    """`repair_trace` for many rows (final ratios) at once: the same law, stepped in time with numpy
    across the rows (the per-row Python loop would cost a millisecond per row in a sweep).

    Args:
        speed_mps: reference samples (N+1); infeasible: (k, N); ratio_scale: (k,).

    Returns:
        Achieved speed samples (k, N+1).
    """
    k_rows, n = infeasible.shape
    v_ref = np.asarray(speed_mps, dtype=float)
    u = np.tile(v_ref, (k_rows, 1))
    steps = np.flatnonzero(infeasible.any(axis=0))
    if steps.size == 0:
        return u
    v_top = float(v_ref.max())
    table, m_eq = _net_force_tables(c, ratio_scale, v_top)  # (k, n_gears + 1, G), (k, n_gears + 1, 1)
    inv_m = 1.0 / m_eq
    accel_tab = table * inv_m  # acceleration on the level, per gear
    grade_acc = np.asarray(grade_force_n, dtype=float)[None, None, :] * inv_m  # (k, g, N)
    last = table.shape[-1] - 2
    h = 1.0 / TABLE_STEP_MPS
    dt = np.diff(time_s)
    prescribed = strategy.repair_gears(time_s[:-1], dt)
    rows = np.arange(k_rows)
    gear_idx = np.arange(1, table.shape[1])

    def accel(x: np.ndarray, k: int) -> np.ndarray:
        j = np.minimum((x * h).astype(np.intp), last)
        f = x * h - j
        if prescribed is not None:
            g = int(prescribed[k])
            t0 = accel_tab[rows, g, j]
            return t0 + f * (accel_tab[rows, g, j + 1] - t0) - grade_acc[:, g, k]
        t0 = accel_tab[rows[:, None], gear_idx, j[:, None]]
        t1 = accel_tab[rows[:, None], gear_idx, (j + 1)[:, None]]
        return (t0 + f[:, None] * (t1 - t0) - grade_acc[:, 1:, k]).max(axis=1)

    k = int(steps[0])
    nxt = 0
    while k < n:
        active = (u[:, k] < v_ref[k] - 1e-9) | infeasible[:, k]
        if not active.any():
            nxt = int(np.searchsorted(steps, k, side="right"))
            if nxt >= steps.size:
                break
            k = int(steps[nxt])
            continue
        u0 = u[:, k]
        um = np.maximum(0.0, u0 + 0.5 * accel(u0, k) * dt[k])
        u1 = np.minimum(v_ref[k + 1], np.maximum(0.0, u0 + accel(um, k) * dt[k]))
        u[:, k + 1] = np.where(active, u1, v_ref[k + 1])
        k += 1
    return u


def _repair_speeds(c: Components, strategy: gearlib.GearStrategy, time_s: np.ndarray, speed_mps: np.ndarray,
                   grade_force_n: np.ndarray, infeasible: np.ndarray, ratio_scale: np.ndarray) -> np.ndarray:
    """Driven speed samples (k, N+1) of rows (final-ratio scales, (k,)) that cannot follow the reference.

    On a level road the closed form `repair_traces_exact` applies: one full-power law (the best gear, or
    one gear throughout), or the strategy's gear of each interval (`repair_gears`, e.g. the prescribed NEDC
    gears) run by run. Road grades change the law from interval to interval, and the trace is stepped
    (`repair_trace(s)`, midpoint); so is a trace that would enter neutral behind the trace.
    """
    if not np.any(grade_force_n):
        v_top = float(np.max(speed_mps))
        law = strategy.repair_gears(time_s[:-1], np.diff(time_s))
        if law is None:  # the best gear at each speed
            return repair_traces_exact(_full_power_accel(c, ratio_scale, v_top), TABLE_STEP_MPS, time_s, speed_mps)
        if law.size and law[0] > 0 and np.all(law == law[0]):  # one gear throughout
            acc = _full_power_accel(c, ratio_scale, v_top, (int(law[0]),))
            return repair_traces_exact(acc[:, 0], TABLE_STEP_MPS, time_s, speed_mps)
        out = repair_traces_exact(_full_power_accel(c, ratio_scale, v_top, tuple(range(c.n_gears + 1))),
                                  TABLE_STEP_MPS, time_s, speed_mps, law=law)
        if out is not None:
            return out
    if ratio_scale.size == 1:
        return repair_trace(c, strategy, time_s, speed_mps, grade_force_n, infeasible[0], float(ratio_scale[0]))[None]
    return repair_traces(c, strategy, time_s, speed_mps, grade_force_n, infeasible, ratio_scale)
