"""Random road grades on a cycle, and what they do to the energy at two (or more) final ratios.

Two profile generators, both seeded (one `np.random.default_rng(seed)` draws every profile up front,
in profile order, so a profile set depends only on its arguments):

* ``paper`` -- the study's method (Sec. 7.1): at every sample of the cycle a slope angle is drawn
  uniformly between 0 and the gradability limit psi_max of eq. 8 in the gear used there, with the
  power the motor can give at that motor speed (`twin.physics.vehicle.gradability_rad`). Gear,
  motor speed and overall ratio come from a flat backward run of the cycle at that ratio. One
  profile set serves every ratio (a *pair* is one road driven with two axles), so the limit is the
  smaller of the ratios' limits: every profile is one that each van could climb by eq. 8. A sample's
  limit is the smaller of its two neighbouring intervals' limits, so the interval grades the backward
  model uses stay within the limit too. Angles are capped at 45 deg (grade 1, the cycle's limit).
  The result is rough (a new random slope every second) and only climbs.
* ``smooth`` -- a road that could exist: the grade is a function of the distance driven (so it
  stays put while the van stands), a stationary Gaussian random field with a squared-exponential
  correlation of length L, drawn as a sum of random cosines (random Fourier features), scaled to a
  chosen RMS grade, with an offset that makes the net climb over the cycle exactly the requested
  height (`net_climb_m` below: the height the backward model's grade force lifts the van).

Energies: the net energy at the pack terminals (what a meter reads; the savings are of it), with the
cells' net energy (E i) beside it, and the consumption at the terminals per km. A graded cycle is
harder than the flat one; where the van cannot follow it the energy is that of the capped torque,
and the result counts those runs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from twin.backward import cycle_intervals, run_backward
from twin.components import build_components
from twin.config import VehicleParams, load_study_figures
from twin.cycles import Cycle
from twin.errors import TwinInputError, param
from twin.gears import GearStrategy, resolve_strategy
from twin.physics import road_load, vehicle
from twin.studies import DEFAULT_SCENE, check_model, describe, new_figure, rows_to_csv, run_model

GENERATORS = ("paper", "smooth")
OUTPUT_FILES = ("grades.csv", "grades.json", "grades.png", "grade_profile.png")
CSV_COLUMNS = ("profile", "fr", "energy_battery_terminal_net_wh", "energy_battery_net_wh", "consumption_wh_per_km",
               "infeasible_s", "soc_end",
               "net_climb_m")
MAX_ANGLE_RAD = math.pi / 4.0  # grade 1 (100 %): the steepest a Cycle accepts
SMOOTH_MAX_GRADE = 0.25  # the smooth generator clips its grade to +/- 25 %
SMOOTH_MODES = 24  # random cosines per smooth profile
SMOOTH_RMS_GRADE = 0.02
"""Default RMS grade of the smooth generator about its mean (2 %; the twin's choice, not the study's)."""
SMOOTH_CORR_LENGTH_M = 300.0
"""Default correlation length of the smooth generator, in distance (the twin's choice, not the study's)."""
SEED = 1
"""Default seed of a profile set."""


# ----------------------------------------------------------------------------------------------- helpers


def sample_distance_m(cycle: Cycle) -> np.ndarray:
    """Distance driven at each sample of the cycle (0 at the first), on the backward model's intervals."""
    iv = cycle_intervals(cycle)
    return np.concatenate([[0.0], np.cumsum(iv["speed_mps"] * iv["dt_s"])])


def net_climb_m(cycle: Cycle, grade: np.ndarray | None = None) -> np.ndarray | float:
    """Height gained over the cycle: sum over intervals of sin(psi) x distance, psi = arctan(mean grade).

    This is the height the backward model's grade force (eq. 3) lifts the van, so the grade work is
    m g times it. `grade` (samples, or (profiles, samples)) replaces the cycle's own grade.
    """
    iv = cycle_intervals(cycle)
    g = np.asarray(cycle.grade if grade is None else grade, dtype=float)
    g_iv = 0.5 * (g[..., :-1] + g[..., 1:])
    h = (road_load.grade_force_n(1.0, 1.0, g_iv) * (iv["speed_mps"] * iv["dt_s"])).sum(axis=-1)
    return float(h) if np.ndim(h) == 0 else h


def _interval_to_sample_limit(limit_iv: np.ndarray) -> np.ndarray:
    """A sample's limit = the smaller of its neighbouring intervals' limits (end samples: their one interval)."""
    left = np.concatenate([limit_iv[:1], limit_iv])
    right = np.concatenate([limit_iv, limit_iv[-1:]])
    return np.minimum(left, right)


def gradability_limit_rad(params: VehicleParams, cycle: Cycle, final_ratios: Sequence[float],
                          gear_strategy: str | None = None) -> np.ndarray:
    """psi_max (eq. 8) at each sample of the cycle, the smallest over the ratios, in [0, 45 deg].

    For each ratio a flat backward run gives gear, overall ratio and motor speed per interval; the
    available power is the motor's envelope torque times its speed in that gear (0 in neutral).
    """
    flat = cycle.with_grade(0.0)
    limit_iv = None
    for fr in final_ratios:
        p = params.with_final_ratio(fr)
        c = build_components(p)
        s = run_backward(p, flat, gear_strategy).series
        w_m = s["motor_speed_rad_s"]
        power_w = np.where(s["gear"] > 0, c.drive_torque_limit_nm(w_m) * w_m, 0.0)
        psi = vehicle.gradability_rad(p, power_w, s["speed_mps"], s["accel_mps2"], s["ratio"])
        psi = np.clip(np.nan_to_num(psi, nan=0.0), 0.0, MAX_ANGLE_RAD)
        limit_iv = psi if limit_iv is None else np.minimum(limit_iv, psi)
    return _interval_to_sample_limit(limit_iv)


# ----------------------------------------------------------------------------------------------- generators


def paper_profiles(limit_rad: np.ndarray, n_profiles: int, seed: int) -> np.ndarray:
    """Grades (rise/run), shape (n_profiles, samples): tan(u psi_max) with u ~ U[0, 1) per sample."""
    rng = np.random.default_rng(seed)
    u = rng.random((int(n_profiles), limit_rad.size))
    return np.tan(u * limit_rad[None, :])


def smooth_profiles(cycle: Cycle, n_profiles: int, seed: int, rms_grade: float = SMOOTH_RMS_GRADE,
                    corr_length_m: float = SMOOTH_CORR_LENGTH_M, net_climb: float = 0.0,
                    max_grade: float = SMOOTH_MAX_GRADE) -> np.ndarray:
    """Distance-based smooth grades (rise/run), shape (n_profiles, samples).

    g(s) = c + a sqrt(2/M) sum_j cos(w_j s + phi_j), w_j ~ N(0, 1/L^2), phi_j ~ U[0, 2 pi): a Gaussian
    field with correlation exp(-d^2 / 2L^2) (as M grows). The zero-mean part is scaled to the RMS
    grade over distance; c (per profile) is solved so that `net_climb_m` equals `net_climb`; grades
    are clipped to +/- `max_grade` (the solve includes the clipping).

    Raises:
        TwinInputError: a non-positive RMS or length, a cycle with no distance, or a net climb that
            needs a mean grade beyond `max_grade`.
    """
    if not rms_grade > 0.0:
        raise TwinInputError(f"{param('rms_grade')} must be > 0, got {100 * rms_grade:g}")
    if not corr_length_m > 0.0:
        raise TwinInputError(f"{param('corr_length_m')} must be > 0, got {corr_length_m:g}")
    s = sample_distance_m(cycle)
    dist = s[-1]
    if dist <= 0.0:
        raise TwinInputError(f"cycle '{cycle.name}' covers no distance: a distance-based grade needs motion")
    if abs(net_climb) >= 0.95 * max_grade * dist:
        raise TwinInputError(f"{param('net_climb_m')} {net_climb:g} over {dist / 1000:.2f} km needs a mean grade of "
                             f"{100 * net_climb / dist:.1f} %, beyond the {100 * max_grade:g} % the smooth "
                             f"generator allows")
    rng = np.random.default_rng(seed)
    n, m = int(n_profiles), SMOOTH_MODES
    omega = rng.normal(0.0, 1.0 / corr_length_m, size=(n, m))
    phase = rng.uniform(0.0, 2.0 * math.pi, size=(n, m))
    field = math.sqrt(2.0 / m) * np.cos(omega[:, :, None] * s[None, None, :] + phase[:, :, None]).sum(axis=1)
    d = np.diff(s)  # distance of each interval
    iv_mean = lambda g: 0.5 * (g[:, :-1] + g[:, 1:])  # noqa: E731 - interval grade, as the model uses it
    field -= ((iv_mean(field) * d).sum(axis=1) / dist)[:, None]
    rms = np.sqrt((iv_mean(field) ** 2 * d).sum(axis=1) / dist)
    field *= (rms_grade / np.where(rms > 0.0, rms, 1.0))[:, None]
    # offset: bisection on the (monotone) net climb of the clipped grade
    lo = np.full(n, -max_grade)
    hi = np.full(n, max_grade)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        h = net_climb_m(cycle, np.clip(field + mid[:, None], -max_grade, max_grade))
        lo = np.where(h < net_climb, mid, lo)
        hi = np.where(h < net_climb, hi, mid)
    return np.clip(field + (0.5 * (lo + hi))[:, None], -max_grade, max_grade)


def make_profiles(params: VehicleParams, cycle: Cycle, final_ratios: Sequence[float], n_profiles: int, seed: int,
                  generator: str = "paper", gear_strategy: str | None = None, rms_grade: float = SMOOTH_RMS_GRADE,
                  corr_length_m: float = SMOOTH_CORR_LENGTH_M, net_climb: float | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """The profile set (grades per sample) and, for 'paper', the psi_max limit per sample [rad].

    Raises:
        TwinInputError: unknown generator, n_profiles < 1, or a net climb given to 'paper'.
    """
    if generator not in GENERATORS:
        raise TwinInputError(f"unknown grade generator {generator!r} (valid: {', '.join(GENERATORS)})")
    if int(n_profiles) < 1:
        raise TwinInputError(f"{param('n_profiles')} must be at least 1, got {n_profiles}")
    if generator == "paper":
        if net_climb is not None:
            raise TwinInputError(f"{param('net_climb_m')} applies to {param('generator')} smooth (the paper's grades only climb, "
                                 "their height is whatever the draw gives)")
        limit = gradability_limit_rad(params, cycle, final_ratios, gear_strategy)
        return paper_profiles(limit, n_profiles, seed), limit
    return smooth_profiles(cycle, n_profiles, seed, rms_grade, corr_length_m, net_climb or 0.0), None


# ----------------------------------------------------------------------------------------------- runs


def _run_profiles(model: str, params: VehicleParams, cycle: Cycle, final_ratios: Sequence[float],
                  grades: np.ndarray, first_profile: int, gear_strategy: str | None,
                  scene: str) -> list[dict[str, Any]]:
    """Executor task: every profile of a chunk at every ratio (a pure function of its arguments)."""
    per_fr = [params.with_final_ratio(fr) for fr in final_ratios]
    rows = []
    for j, g in enumerate(np.atleast_2d(grades)):
        cyc = cycle.with_grade(g)
        climb = net_climb_m(cyc)
        for fr, p in zip(final_ratios, per_fr):
            s = run_model(model, p, cyc, gear_strategy, scene).summary
            rows.append({"profile": first_profile + j, "fr": float(fr),
                         "energy_battery_terminal_net_wh": float(s["energy_battery_terminal_net_wh"]),
                         "energy_battery_net_wh": float(s["energy_battery_net_wh"]),
                         "consumption_wh_per_km": float(s["consumption_wh_per_km"]),
                         "infeasible_s": float(s["trace"]["infeasible_s"]), "soc_end": float(s["soc_end"]),
                         "net_climb_m": float(climb)})
    return rows


def run_grades(params: VehicleParams, cycle: Cycle, final_ratios: Sequence[float], n_profiles: int | None = None,
               seed: int = SEED, generator: str = "paper", model: str = "backward", gear_strategy: str | GearStrategy | None = None,
               scene: str = DEFAULT_SCENE, executor: Any = None, rms_grade: float = SMOOTH_RMS_GRADE,
               corr_length_m: float = SMOOTH_CORR_LENGTH_M, net_climb: float | None = None,
               keep_profiles: bool = False) -> dict[str, Any]:
    """The grade study: one profile set, every ratio, statistics and savings against the first ratio.

    Args:
        params: base parameters.
        cycle: the cycle (its own grade is replaced).
        final_ratios: the ratios; the first is the baseline of the savings.
        n_profiles: number of profiles (>= 1); None = the study's (`grade_profiles_per_ratio` of the study
            figures, 80).
        seed: seed of the profile set.
        generator: 'paper' or 'smooth'.
        model: 'backward' or 'forward'.
        gear_strategy: None = the parameter file's.
        scene: forward model scene.
        executor: runs the profile chunks; None = in process for the backward model, a local pool on
            every core for the forward model.
        rms_grade: smooth generator: RMS grade about the mean (fraction, 0.02 = 2 %).
        corr_length_m: smooth generator: correlation length in distance [m].
        net_climb: smooth generator: net height gained over the cycle [m]; None = 0 (not allowed for 'paper').
        keep_profiles: also return the grade arrays (key ``profiles_grade``, not JSON-friendly).

    Returns:
        A dict: settings, ``flat`` (per ratio), ``per_ratio`` statistics, ``savings``, ``profiles``
        (net climb, mean and max grade), ``runs`` (one row per profile and ratio, profile order).
    """
    check_model(model)
    if n_profiles is None:
        n_profiles = load_study_figures(params).grade_profiles_per_ratio
    frs = [float(x) for x in final_ratios]
    if not frs:
        raise TwinInputError("the grade study needs at least one final ratio")
    gear_strategy = resolve_strategy(params, cycle, gear_strategy)  # parsed once; the graded cycles keep its gears
    grades, limit = make_profiles(params, cycle, frs, n_profiles, seed, generator, gear_strategy, rms_grade,
                                  corr_length_m, net_climb)
    if executor is None:
        from twin.executor import LocalExecutor, SerialExecutor

        executor = SerialExecutor() if model == "backward" else LocalExecutor(desc="grade runs")
    n = grades.shape[0]
    workers = int(getattr(executor, "n_workers", 1))
    n_chunks = 1 if workers <= 1 else min(n, 4 * workers)
    bounds = np.linspace(0, n, n_chunks + 1).round().astype(int)
    tasks = [(model, params, cycle, frs, grades[a:b], int(a), gear_strategy, scene)
             for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
    rows = [r for chunk in executor.map(_run_profiles, tasks) for r in chunk]

    flat_cycle = cycle.with_grade(0.0)
    flat = {}
    for fr in frs:
        s = run_model(model, params.with_final_ratio(fr), flat_cycle, gear_strategy, scene).summary
        flat[f"{fr:g}"] = {"fr": fr, "energy_battery_terminal_net_wh": s["energy_battery_terminal_net_wh"],
                           "energy_battery_net_wh": s["energy_battery_net_wh"],
                           "consumption_wh_per_km": s["consumption_wh_per_km"],
                           "infeasible_s": s["trace"]["infeasible_s"], "gear_strategy": s.get("gear_strategy")}
    by_fr = {fr: [r for r in rows if r["fr"] == fr] for fr in frs}
    per_ratio = []
    for fr in frs:
        rr = by_fr[fr]
        inf = np.array([r["infeasible_s"] for r in rr])
        flat_inf = flat[f"{fr:g}"]["infeasible_s"]
        per_ratio.append({
            "fr": fr,
            "energy_battery_terminal_net_wh": describe(r["energy_battery_terminal_net_wh"] for r in rr),
            "energy_battery_net_wh": describe(r["energy_battery_net_wh"] for r in rr),
            "consumption_wh_per_km": describe(r["consumption_wh_per_km"] for r in rr),
            "runs_infeasible": int((inf > 0).sum()),
            "runs_more_infeasible_than_flat": int((inf > flat_inf).sum()),
            "infeasible_s": describe(inf),
        })
    base = np.array([r["energy_battery_terminal_net_wh"] for r in by_fr[frs[0]]])  # savings: at the terminals
    base_inf = np.array([r["infeasible_s"] for r in by_fr[frs[0]]])
    savings = []
    for fr in frs[1:]:
        e = np.array([r["energy_battery_terminal_net_wh"] for r in by_fr[fr]])
        inf = np.array([r["infeasible_s"] for r in by_fr[fr]])
        d = base - e
        savings.append({"fr": fr, "vs_fr": frs[0], "saving_wh": describe(d), "saving_pct": describe(100.0 * d / base),
                        "pairs_saving": int((d > 0).sum()), "pairs": int(d.size),
                        "pairs_both_follow": int(((inf == 0) & (base_inf == 0)).sum())})
    climbs = np.array([r["net_climb_m"] for r in by_fr[frs[0]]])
    out: dict[str, Any] = {
        "cycle": cycle.name, "generator": generator, "profiles": int(n), "seed": int(seed), "model": model,
        "gear_strategy": flat[f"{frs[0]:g}"]["gear_strategy"], "final_ratios": frs,
        "settings": ({"rms_grade_pct": 100 * rms_grade, "corr_length_m": corr_length_m,
                      "net_climb_m": net_climb or 0.0} if generator == "smooth"
                     else {"limit": "psi_max of eq. 8, smallest over the ratios, capped at 45 deg"}),
        "flat": flat, "per_ratio": per_ratio, "savings": savings,
        "profiles_stats": {"net_climb_m": describe(climbs),
                           "mean_grade_pct": float(100 * grades.mean()),
                           "max_grade_pct": float(100 * grades.max()), "min_grade_pct": float(100 * grades.min())},
        "runs": rows,
    }
    if keep_profiles:
        out["profiles_grade"] = grades
        out["limit_rad"] = limit
    return out


# ----------------------------------------------------------------------------------------------- output


def figure(result: dict[str, Any]):  # noqa: ANN201
    """Fig. 12: distribution of the battery energy per ratio, and the saving per profile pair."""
    from twin.plots import label

    frs = result["final_ratios"]
    ncols = 2 if len(frs) > 1 else 1
    fig, axes = new_figure(1, ncols, height_in=3.8)
    ax = axes[0]
    energies = {fr: np.array([r["energy_battery_terminal_net_wh"] for r in result["runs"] if r["fr"] == fr])
                for fr in frs}
    allv = np.concatenate(list(energies.values()))
    bins = np.linspace(allv.min(), allv.max(), 25) if allv.max() > allv.min() else 10
    for k, fr in enumerate(frs):
        ax.hist(energies[fr] / 1000.0, bins=bins / 1000.0 if not isinstance(bins, int) else bins, alpha=0.55,
                color=f"C{k}", label=f"final ratio {fr:g} (mean {energies[fr].mean():.0f} Wh)")
        ax.axvline(result["flat"][f"{fr:g}"]["energy_battery_terminal_net_wh"] / 1000.0, color=f"C{k}", ls="--", lw=1)
    ax.set_xlabel(label("Net energy at the pack terminals per cycle", "kWh"))
    ax.set_ylabel(label("Profiles", "-"))
    ax.set_title(f"{result['cycle']}, {result['profiles']} {result['generator']} grade profiles (dashed: flat)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    if ncols == 2:
        ax2 = axes[1]
        base = energies[frs[0]]
        for k, fr in enumerate(frs[1:], start=1):
            d = base - energies[fr]
            jitter = np.random.default_rng(0).uniform(-0.15, 0.15, d.size)  # display only
            ax2.plot(k + jitter, d, "o", ms=3, color=f"C{k}", alpha=0.7)
            ax2.plot([k - 0.3, k + 0.3], [d.mean()] * 2, color="k", lw=1.5)
        ax2.axhline(0.0, color="0.5", lw=0.6)
        ax2.set_xticks(range(1, len(frs)), [f"{fr:g} vs {frs[0]:g}" for fr in frs[1:]])
        ax2.set_ylabel(label("Saving per profile pair", "Wh"))
        ax2.set_title("Energy saved against the first ratio (bar: mean)")
        ax2.grid(alpha=0.3)
    return fig


def profile_figure(cycle: Cycle, grades: np.ndarray, limit_rad: np.ndarray | None, generator: str):  # noqa: ANN201
    """Fig. 11: one grade profile on the cycle (and the eq. 8 limit for the paper's generator)."""
    from twin.plots import label

    fig, (ax,) = new_figure(height_in=3.6)
    t = cycle.time_s
    ax.plot(t, 100.0 * grades[0], color="tab:brown", lw=0.6, label="grade, profile 0")
    if limit_rad is not None:
        ax.plot(t, 100.0 * np.tan(limit_rad), color="0.3", lw=0.6, alpha=0.6, label="limit tan(psi_max), eq. 8")
    ax.set_xlabel(label("Time", "s"))
    ax.set_ylabel(label("Grade", "%"))
    ax.grid(alpha=0.3)
    ax2 = ax.twinx()
    ax2.plot(t, cycle.speed_kph, color="tab:blue", lw=0.8, alpha=0.6)
    ax2.set_ylabel(label("Speed", "km/h"), color="tab:blue")
    ax.set_title(f"Road grade profile ({generator} generator) on {cycle.name}")
    ax.legend(loc="upper left", fontsize=8)
    return fig


def write_outputs(out_dir: str | Path, result: dict[str, Any], cycle: Cycle) -> list[Path]:
    """grades.csv (one row per run), grades.json, grades.png (Fig. 12), grade_profile.png (Fig. 11)."""
    from twin.io import to_json, write_text
    from twin.io import save_figure

    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    public = {k: v for k, v in result.items() if k not in ("profiles_grade", "limit_rad")}
    write_text(d / "grades.csv", rows_to_csv(result["runs"], CSV_COLUMNS))
    write_text(d / "grades.json", to_json(public) + "\n")
    save_figure(figure(result), str(d / "grades.png"))
    save_figure(profile_figure(cycle, result["profiles_grade"], result.get("limit_rad"), result["generator"]),
                str(d / "grade_profile.png"))
    return [d / n for n in OUTPUT_FILES]


def format_text(result: dict[str, Any]) -> str:
    """Statistics per ratio and the savings, as a few lines."""
    ps = result["profiles_stats"]
    lines = [f"{result['cycle']}: {result['profiles']} {result['generator']} grade profiles (seed {result['seed']}, "
             f"{result['model']} model, {result['gear_strategy']} gears); net climb "
             f"{ps['net_climb_m']['mean']:.0f} m mean "
             f"({ps['net_climb_m']['min']:.0f}..{ps['net_climb_m']['max']:.0f}), "
             f"mean grade {ps['mean_grade_pct']:.2f} %",
             ("net energy at the pack terminals per run: mean, std, min, max [Wh]; consumption at the terminals "
              "[Wh/km]; the flat road [Wh]; runs in which the van cannot follow the trace, and runs in which it "
              "cannot follow for more seconds than on the flat road"),
             f"{'final ratio':>11} {'mean [Wh]':>9} {'std [Wh]':>8} {'min [Wh]':>8} {'max [Wh]':>8} {'[Wh/km]':>7} "
             f"{'flat [Wh]':>9} {'cannot follow':>17} {'longer than flat':>16}"]
    for r in result["per_ratio"]:
        e, c = r["energy_battery_terminal_net_wh"], r["consumption_wh_per_km"]
        fl = result["flat"][f"{r['fr']:g}"]
        lines.append(f"{r['fr']:11.3f} {e['mean']:9.1f} {e['std']:8.1f} {e['min']:8.1f} {e['max']:8.1f} "
                     f"{c['mean']:7.1f} {fl['energy_battery_terminal_net_wh']:9.1f} "
                     f"{r['runs_infeasible']:>11d}/{e['n']:<5d} "
                     f"{r['runs_more_infeasible_than_flat']:>16d}")
    for s in result["savings"]:
        w, p = s["saving_wh"], s["saving_pct"]
        lines.append(f"saving {s['fr']:g} vs {s['vs_fr']:g} (> 0: {s['fr']:g} uses less): {w['mean']:.1f} Wh mean ({p['mean']:.2f} %), std "
                     f"{w['std']:.1f} Wh, {w['min']:.1f}..{w['max']:.1f} Wh; "
                     f"{s['pairs_saving']}/{s['pairs']} pairs save; "
                     f"{s['pairs_both_follow']} pairs where both follow the trace")
    return "\n".join(lines)
