"""Parameters fitted to measured runs: bounded robust least squares on the per-sample residuals.

The backward model (fast) is driven along each run's measured speed exactly as `twin validate` does;
the residuals are model minus test on the measured samples, per channel scaled by a fixed typical error
(battery power 100 W, current 1 A, wheel force 20 N) so that the channels weigh alike; dropouts are left
out. Extra residual blocks (`extra`: e.g. `twin.lab.targets.TargetResiduals`, scalar targets in standard
deviations) join them: each block has a `base` parameter set, the fitted keys are applied to it and its
`residuals(params)` are appended. `scipy.optimize.least_squares` (trust-region reflective, `soft_l1`
loss) fits the chosen dotted keys of the parameter file, jointly over every run (each run keeps its own
sidecar overrides, e.g. its final ratio) and every block. Standard errors and correlations come from the
Jacobian at the solution,
cov = s^2 (J^T J)^-1 with s^2 the residual variance; a pair whose correlation exceeds
`UNIDENTIFIABLE_CORRELATION` in size, or a key the data do not move, is named as not identifiable.

`forward_check` re-validates the start and the fitted set with the forward (MuJoCo) model on every run,
as `twin validate --model forward` does, and says whether that model confirms the fit (its net battery
energy within `FORWARD_CHECK_TOLERANCE_PCT` of the test on every run).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from twin.config import VehicleParams, apply_overrides, to_dict
from twin.errors import TwinInputError, param
from twin.lab.measured import MeasuredRun

RESIDUAL_SCALES = {"battery_power_w": 100.0, "battery_current_a": 1.0, "wheel_force_n": 20.0}
"""Typical measurement error per channel: the residuals are divided by it."""
UNIDENTIFIABLE_CORRELATION = 0.98
FORWARD_CHECK_TOLERANCE_PCT = 2.0
"""`forward_check` confirms a fit when the forward model with the fitted set misses the measured net battery
energy by at most this much (%) on every run: forward and backward agree within 1.8 % on the bundled cycles
(README), so a larger miss is more than the two models' own difference."""
WORSE_SLACK_PCT = 0.005
"""A fit makes a validation figure worse when it moves the model's error away from the test by more than this
(percentage points): half the last digit the tables print, so that "worse" never reads as two equal numbers."""
TABLE_ENERGIES = ("battery_discharge_wh", "battery_regen_wh", "battery_net_wh", "wheel_positive_wh")
"""The energies of the before/after and forward-check tables (their model-vs-test difference in %)."""
DEFAULT_RELATIVE_BOUND = 0.5
"""Default bounds: the start value +/- 50 % (at most 1 for an efficiency); where an end is no valid value
of the parameter, `calibrate` says so and asks for --bounds."""


def get_dotted(params: VehicleParams, key: str) -> float:
    """The numeric value of a dotted key (TwinInputError if unknown or not a number)."""
    node: Any = to_dict(params)
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            raise TwinInputError(f"{param('keys')}: unknown parameter key {key!r}")
        node = node[part]
    if node is None and key.startswith("road_load."):  # derived from the vehicle data: start from that value
        from twin.physics.road_load import road_load_coefficients

        node = getattr(road_load_coefficients(params), key.split(".", 1)[1])
    if isinstance(node, dict):
        raise TwinInputError(f"{param('keys')}: {key!r} is a section of the parameter file, not a number; name one of its "
                             f"keys ({', '.join(f'{key}.{k}' for k in node)})")
    if isinstance(node, list):
        raise TwinInputError(f"{param('keys')}: parameter {key!r} is a list ({len(node)} values), not one number")
    if isinstance(node, int) and not isinstance(node, bool):
        raise TwinInputError(f"{param('keys')}: parameter {key!r} is a whole number (a count or a version), which least squares "
                             f"cannot fit")
    if not isinstance(node, float) or not math.isfinite(node):
        raise TwinInputError(f"{param('keys')}: parameter {key!r} is not a number (it is {node!r})")
    return float(node)


def default_bounds(key: str, x0: float) -> tuple[float, float]:
    """Start value +/- 50 % (a zero start: 0 .. 1), at most 1 for efficiencies."""
    if x0 == 0.0:
        lo, hi = 0.0, 1.0
    else:
        lo, hi = sorted((x0 * (1 - DEFAULT_RELATIVE_BOUND), x0 * (1 + DEFAULT_RELATIVE_BOUND)))
    if key.endswith("efficiency"):
        hi = min(hi, 1.0)
    return lo, hi


def parse_bounds(texts: list[str], keys: list[str]) -> dict[str, tuple[float, float]]:
    """--bounds KEY=LO:HI texts; LO < HI, the key one of the fitted ones."""
    out = {}
    for text in texts:
        key, sep, rng = text.partition("=")
        lo_s, sep2, hi_s = rng.partition(":")
        if not sep or not sep2:
            raise TwinInputError(f"{param('bounds')} expects KEY=LO:HI, got {text!r}")
        if key not in keys:
            raise TwinInputError(f"{param('bounds')}: {key!r} is not one of the fitted keys ({', '.join(keys)})")
        if key in out:
            raise TwinInputError(f"{param('bounds')}: {key!r} is given twice")
        try:
            lo, hi = float(lo_s), float(hi_s)
        except ValueError:
            raise TwinInputError(f"{param('bounds')} {text!r}: LO and HI must be numbers") from None
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
            raise TwinInputError(f"{param('bounds')} {text!r}: needs LO < HI")
        out[key] = (lo, hi)
    return out


def _check_bounds(base: VehicleParams, keys: list[str], lo: np.ndarray, hi: np.ndarray, given: set[str],
                  run: str) -> None:
    """Both ends of every bound, and the four corners of every pair of bounds, give a valid parameter set
    with `base` (enough for the file's range and ordering rules, which are each on one or two keys)."""
    def where(k: str) -> str:
        return f"{param('bounds')} for {k}" if k in given else f"the default bounds of {k} (start +/- 50 %)"

    for j, k in enumerate(keys):
        for edge in (lo[j], hi[j]):
            try:
                apply_overrides(base, [f"{k}={float(edge)!r}"])
            except TwinInputError as exc:
                hint = "" if k in given else f"; give {param('bounds')} {k}=LO:HI"
                raise TwinInputError(f"{where(k)}: {edge:g} is not a valid value{run} ({exc.template}){hint}") from None
    for a in range(len(keys)):
        for b in range(a + 1, len(keys)):
            for xa in (lo[a], hi[a]):
                for xb in (lo[b], hi[b]):
                    try:
                        apply_overrides(base, [f"{keys[a]}={float(xa)!r}", f"{keys[b]}={float(xb)!r}"])
                    except TwinInputError as exc:
                        raise TwinInputError(f"{where(keys[a])} and {where(keys[b])} together allow an invalid "
                                             f"set{run} at {keys[a]}={xa:g}, {keys[b]}={xb:g} ({exc}); narrow them"
                                             ) from None


class ResidualBlock(Protocol):
    """Residuals beyond the measured runs' (e.g. scalar targets): the fitted keys are applied to `base`."""

    base: VehicleParams

    def residuals(self, params: VehicleParams) -> np.ndarray: ...


class _Problem:
    """The runs, their base parameters and the fitted keys: residual vector of a parameter vector.

    What does not depend on the parameters is prepared once: each run's driven cycle and gears, its test
    channels and where its samples fall in the model's steps; runs that
    share their base parameters share one parameter set per vector.
    """

    def __init__(self, runs: list[MeasuredRun], bases: list[VehicleParams], keys: list[str], smooth_s: float,
                 step_s: float, extra: Sequence[ResidualBlock] = ()) -> None:
        from twin.lab.validation import driven_cycle, gear_strategy_for, test_channels

        self.runs, self.bases, self.keys = runs, bases, keys
        self.extra = list(extra)
        self.cycles = [driven_cycle(r, smooth_s, step_s) for r in runs]
        self.strategies = [gear_strategy_for(r, p, None)[0] for r, p in zip(runs, bases)]
        self.n_evals = 0
        self.distinct_bases: list[VehicleParams] = []
        self.base_index: list[int] = []  # run -> index of its base among the distinct ones
        for p in bases:
            j = next((j for j, q in enumerate(self.distinct_bases) if q is p or q == p), len(self.distinct_bases))
            if j == len(self.distinct_bases):
                self.distinct_bases.append(p)
            self.base_index.append(j)
        self._params_x: tuple[float, ...] | None = None
        self._params: list[VehicleParams | None] = []
        # per run: (quantity, test values, scale) of the channels it has; the samples' model steps, once known
        self._tests = []
        for run in runs:
            test = test_channels(run)
            self._tests.append([(q, test[q], scale) for q, scale in RESIDUAL_SCALES.items() if test.get(q) is not None])
        self._index: list[tuple[np.ndarray, tuple[np.ndarray, np.ndarray]] | None] = [None] * len(runs)
        if runs and not any(self._tests):
            raise TwinInputError("calibrate: no measured run has battery power, battery current or wheel force "
                                 "to fit to")

    def params_at(self, i: int, x: np.ndarray) -> VehicleParams:
        key = tuple(map(float, x))
        if key != self._params_x:
            self._params_x, self._params = key, [None] * len(self.distinct_bases)
        j = self.base_index[i]
        if self._params[j] is None:
            self._params[j] = self.with_keys(self.distinct_bases[j], x)
        return self._params[j]

    def with_keys(self, base: VehicleParams, x: np.ndarray) -> VehicleParams:
        """`base` with the fitted keys set to x."""
        return apply_overrides(base, [f"{k}={float(v)!r}" for k, v in zip(self.keys, x)])

    def result_at(self, i: int, x: np.ndarray) -> Any:
        """The backward model's result on run i with parameters x."""
        from twin.backward import run_backward

        return run_backward(self.params_at(i, x), self.cycles[i], self.strategies[i], repair=False)

    def figures(self, x: np.ndarray) -> list[dict[str, Any]]:
        from twin.lab.validation import compare

        return [compare(run, self.result_at(i, x)) for i, run in enumerate(self.runs)]

    def _model_samples(self, i: int, res: Any) -> dict[str, np.ndarray]:
        from twin.lab.validation import model_at_samples, result_index

        t_model = np.asarray(res.series["time_s"], dtype=float)
        cached = self._index[i]
        if cached is None or not np.array_equal(cached[0], t_model):  # the same steps on every call, in fact
            cached = self._index[i] = (t_model, result_index(self.runs[i], res))
        return model_at_samples(self.runs[i], res, cached[1])

    def residuals(self, x: np.ndarray) -> np.ndarray:
        self.n_evals += 1
        parts = []
        for i, tests in enumerate(self._tests):
            if not tests:
                continue
            model = self._model_samples(i, self.result_at(i, x))
            for q, test, scale in tests:
                r = (model[q] - test) / scale
                parts.append(np.nan_to_num(r, nan=0.0))  # dropouts (and force at rest) weigh nothing
        parts += [np.asarray(b.residuals(self.with_keys(b.base, x)), dtype=float) for b in self.extra]
        return np.concatenate(parts)


def calibrate(runs: list[MeasuredRun], bases: list[VehicleParams], keys: list[str],
              bounds: dict[str, tuple[float, float]] | None = None, smooth_s: float | None = None, step_s: float = 1.0,
              loss: str = "soft_l1", extra: Sequence[ResidualBlock] = ()) -> dict[str, Any]:
    """Fit `keys` to the runs and the `extra` residual blocks; returns start and fitted values, standard
    errors, correlations, warnings."""
    from scipy.optimize import least_squares

    if smooth_s is None:  # validation's smoothing of the measured speed for the backward model
        from twin.lab.validation import DEFAULT_SMOOTH_S

        smooth_s = DEFAULT_SMOOTH_S["backward"]
    if not keys:
        raise TwinInputError(f"{param('keys')}: name at least one parameter key")
    if len(set(keys)) != len(keys):
        raise TwinInputError(f"{param('keys')}: a key is named twice")
    if not runs and not extra:
        raise TwinInputError("calibrate: nothing to fit to (no measured run, no targets)")
    ref = bases[0] if bases else extra[0].base
    x0 = np.array([get_dotted(ref, k) for k in keys])
    bounds = dict(bounds or {})
    lo = np.empty_like(x0)
    hi = np.empty_like(x0)
    for j, k in enumerate(keys):
        lo[j], hi[j] = bounds.get(k, default_bounds(k, x0[j]))
    x_start = np.clip(x0, lo, hi)
    prob = _Problem(runs, bases, keys, smooth_s, step_s, extra)
    for j, base in enumerate(prob.distinct_bases):
        run = runs[prob.base_index.index(j)] if len(prob.distinct_bases) > 1 else None
        _check_bounds(base, keys, lo, hi, set(bounds), "" if run is None else f" with run {run.name}'s parameters")
    for block in prob.extra:
        if all(block.base is not b and block.base != b for b in prob.distinct_bases):
            _check_bounds(block.base, keys, lo, hi, set(bounds), " with the targets' parameters")
    try:
        r0 = prob.residuals(x_start)
        sol = least_squares(prob.residuals, x_start, bounds=(lo, hi), loss=loss, f_scale=3.0,
                            x_scale=np.abs(x_start) + 1e-3, diff_step=1e-4, xtol=1e-10, ftol=1e-10, gtol=1e-10,
                            max_nfev=200)
    except TwinInputError as exc:  # a combination of values within the bounds that is no valid van
        raise TwinInputError(f"{param('keys')}: the fit reached a parameter set that is not valid ({exc.template}); narrow {param('bounds')}"
                             ) from None
    m, n = sol.fun.size, len(keys)
    jac = sol.jac
    s2 = float(sol.fun @ sol.fun) / max(1, m - n)
    jtj = jac.T @ jac
    warnings: list[str] = []
    col = np.sqrt(np.diag(jtj))
    dead = [keys[j] for j in range(n) if col[j] <= 1e-9 * max(1.0, col.max())]
    for k in dead:
        warnings.append(f"{k}: the data do not depend on it (not identifiable)")
    cov = s2 * np.linalg.pinv(jtj)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    pairs = []
    for a in range(n):
        for b in range(a + 1, n):
            if keys[a] in dead or keys[b] in dead:
                continue
            c = corr[a, b]
            if not np.isfinite(c) or abs(c) > UNIDENTIFIABLE_CORRELATION:
                pairs.append((keys[a], keys[b], float(c)))
                warnings.append(f"{keys[a]} and {keys[b]} cannot be told apart by these data (correlation "
                                f"{c:+.3f}); fix one of them or add data that separates them")
    edge = 1e-4 * (hi - lo)  # on a bound, whether or not the solver still counts it as active there
    at_bound = [keys[j] for j in range(n)
                if sol.active_mask[j] != 0 or sol.x[j] - lo[j] <= edge[j] or hi[j] - sol.x[j] <= edge[j]]
    for k in at_bound:
        warnings.append(f"{k} ended at its bound; widen --bounds if that is physically possible")
    return {
        "keys": keys, "start": dict(zip(keys, map(float, x0))), "fitted": dict(zip(keys, map(float, sol.x))),
        "bounds": {k: [float(a), float(b)] for k, a, b in zip(keys, lo, hi)},
        "standard_error": dict(zip(keys, map(float, se))),
        "correlation": {a: {b: float(corr[i, j]) for j, b in enumerate(keys)} for i, a in enumerate(keys)},
        "unidentifiable_pairs": [list(p) for p in pairs], "not_identifiable": dead,
        "cost_start": 0.5 * float(r0 @ r0), "cost_end": 0.5 * float(sol.fun @ sol.fun),
        "residual_rms": math.sqrt(2 * 0.5 * float(sol.fun @ sol.fun) / m), "n_residuals": int(m),
        "n_evaluations": prob.n_evals, "status": sol.message, "warnings": warnings, "loss": loss,
        "_problem": prob,
    }


def figure_row(fig: dict[str, Any]) -> dict[str, float | None]:
    """A validation's figures as the tables show them: `TABLE_ENERGIES` as '<name>_diff_pct' (model vs
    test, %) and the per-sample RMSEs as '<quantity>_rmse'."""
    row: dict[str, float | None] = {}
    for q in TABLE_ENERGIES:
        if q in fig["energy"]:
            row[q + "_diff_pct"] = fig["energy"][q]["diff_pct"]
    for q, st in fig["samples"].items():
        if "rmse" in st:
            row[q + "_rmse"] = st["rmse"]
    return row


def validation_verdicts(before_after: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per run of a before/after table (`twin calibrate`): whether the fit made its validation better or
    worse, judged by the net battery energy's error against the test (the figure a calibration is for);
    runs without battery power are left out."""
    out = []
    for row in before_after:
        b, a = row.get("battery_net_wh_diff_pct", [None, None])
        if b is None or a is None:
            continue
        out.append({"run": row["run"], "before_pct": b, "after_pct": a,
                    "worse": bool(abs(a) > abs(b) + WORSE_SLACK_PCT)})
    return out


def verdict_text(v: dict[str, Any]) -> str:
    """One line: what the fit did to a run's validation."""
    word = ("worse" if v["worse"] else "better" if abs(v["after_pct"]) < abs(v["before_pct"]) - WORSE_SLACK_PCT
            else "neither better nor worse")
    return (f"the fit made the validation {word} on {v['run']}: net battery energy off the test by "
            f"{v['before_pct']:+.2f} % before, {v['after_pct']:+.2f} % after")


def forward_check(prob: _Problem, x_start: np.ndarray, x_fit: np.ndarray, backward_start: list[dict[str, Any]],
                  backward_fit: list[dict[str, Any]], scene: str, tolerance_pct: float = FORWARD_CHECK_TOLERANCE_PCT
                  ) -> dict[str, Any]:
    """The start and fitted sets on the forward model, run by run, against the backward figures.

    Each run is validated as `twin validate --model forward` does it (`twin.lab.validation.validate_run`:
    the run's gears, the forward model's own speed averaging, no look-ahead). A run confirms the fit when
    the forward model with the fitted set misses its net battery energy by at most `tolerance_pct` and
    by no more than with the start set (`WORSE_SLACK_PCT`); the check confirms it when every run that logs
    battery power does (None: no run does), and contradicts it otherwise.
    """
    from twin.lab.validation import validate_run

    rows = []
    for i, run in enumerate(prob.runs):
        fwd = [validate_run(run, prob.params_at(i, x), "forward", scene) for x in (x_start, x_fit)]
        table = [figure_row(f) for f in (backward_start[i], backward_fit[i], *fwd)]
        figures = {q: {"backward": [table[0][q], table[1].get(q)], "forward": [table[2].get(q), table[3].get(q)]}
                   for q in table[0]}
        net = fwd[1]["energy"].get("battery_net_wh", {}).get("diff_pct")
        net0 = fwd[0]["energy"].get("battery_net_wh", {}).get("diff_pct")
        worse = None if net is None or net0 is None else bool(abs(net) > abs(net0) + WORSE_SLACK_PCT)
        rows.append({"run": run.name, "figures": figures, "forward_net_diff_pct": net,
                     "forward_start_net_diff_pct": net0, "forward_worse": worse,
                     "confirmed": None if net is None else bool(abs(net) <= tolerance_pct and not worse),
                     "forward_gears": fwd[1]["gears"], "forward_warnings": fwd[1]["model_warnings"]})
    judged = [r["confirmed"] for r in rows if r["confirmed"] is not None]
    return {"model": "forward", "scene": str(scene), "tolerance_pct": float(tolerance_pct),
            "criterion": f"forward model with the fitted set: net battery energy within +/-{tolerance_pct:g} % "
                         "of the test on every run, and no further from it than with the start set",
            "runs": rows, "confirmed": all(judged) if judged else None}


# ------------------------------------------------------------------------------------ plots


def before_after_figure(name: str, before: dict[str, Any], after: dict[str, Any]):  # noqa: ANN201 - Figure
    """One run, before and after the fit: battery power (test, model at the start, model fitted) over time
    and its residual (model - test) before and after. `before`/`after` are `twin.lab.validation.compare`
    results of the same run (their `series`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from twin.lab.validation import SAMPLE_LABELS

    s0, s1 = before["series"], after["series"]
    t = s0["time_s"]
    q = next((k for k in RESIDUAL_SCALES if s0["test"].get(k) is not None), None)
    fig, axes = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True)
    if q is None:  # nothing the fit could compare over time
        axes[0].text(0.5, 0.5, "no battery power, current or wheel force in this run", ha="center",
                     transform=axes[0].transAxes)
    else:
        words, *unit = SAMPLE_LABELS[q]
        axes[0].plot(t, s0["test"][q] * unit[1], lw=0.8, color="0.3", label="test")
        axes[0].plot(t, s0["model"][q] * unit[1], lw=0.7, color="tab:orange", alpha=0.8, label="model, start")
        axes[0].plot(t, s1["model"][q] * unit[1], lw=0.7, color="tab:red", label="model, fitted")
        axes[0].set_ylabel(f"{words} [{unit[0]}]")
        for s, color, label in ((s0, "tab:orange", "start"), (s1, "tab:red", "fitted")):
            r = (s["model"][q] - s["test"][q]) * unit[1]
            rms = float(np.sqrt(np.nanmean(r * r)))
            axes[1].plot(t, r, lw=0.6, color=color, alpha=0.8, label=f"{label} (RMS {rms:.3g} {unit[0]})")
        axes[1].axhline(0.0, color="0.5", lw=0.6)
        axes[1].set_ylabel(f"model - test [{unit[0]}]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", fontsize=8)
    axes[1].set_xlabel("time [s]")
    axes[0].set_title(f"{name}: before and after the fit")
    fig.tight_layout()
    return fig


def targets_figure(rows: list[dict[str, Any]], residual_before: list[float]):  # noqa: ANN201
    """The scalar targets' residuals in standard deviations, before and after the fit (bars), with the
    1- and 2-sigma lines; `rows` from `twin.lab.targets.table`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(rows)
    y = np.arange(n)
    fig, ax = plt.subplots(figsize=(9, 0.32 * n + 1.4))
    clip = lambda r: float(np.clip(r, -10.0, 10.0))  # noqa: E731 - bars beyond 10 sigma are drawn at 10
    ax.barh(y + 0.2, [clip(r) for r in residual_before], height=0.4, color="tab:orange", label="start")
    ax.barh(y - 0.2, [clip(r["residual_sigma"]) for r in rows], height=0.4, color="tab:red", label="fitted")
    for x, ls in ((1.0, ":"), (2.0, "--")):
        for sign in (-1, 1):
            ax.axvline(sign * x, color="0.4", lw=0.7, ls=ls)
    ax.axvline(0.0, color="0.2", lw=0.8)
    ax.set_yticks(y, [r["target"] for r in rows], fontsize=7)
    ax.invert_yaxis()
    ax.set_xlim(-10.5, 10.5)
    ax.set_xlabel("(model - target) / sigma  (clipped at +/-10; dotted 1 sigma, dashed 2 sigma)")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3, axis="x")
    fig.tight_layout()
    return fig


def correlation_figure(fit: dict[str, Any]):  # noqa: ANN201 - matplotlib Figure
    """The fitted parameters' correlation matrix (from the Jacobian), with the values written in."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = fit["keys"]
    c = np.array([[fit["correlation"][a][b] for b in keys] for a in keys], dtype=float)
    fig, ax = plt.subplots(figsize=(1.1 * len(keys) + 3.5, 0.9 * len(keys) + 2.0))
    im = ax.imshow(c, vmin=-1.0, vmax=1.0, cmap="RdBu_r")
    for i in range(len(keys)):
        for j in range(len(keys)):
            ax.text(j, i, "-" if not np.isfinite(c[i, j]) else f"{c[i, j]:+.2f}", ha="center", va="center",
                    fontsize=8)
    ax.set_xticks(range(len(keys)), keys, rotation=30, ha="right", fontsize=7)
    ax.set_yticks(range(len(keys)), keys, fontsize=7)
    fig.colorbar(im, ax=ax, shrink=0.8, label="correlation")
    ax.set_title(f"correlation of the fitted parameters (|c| > {UNIDENTIFIABLE_CORRELATION:g}: not identifiable)",
                 fontsize=9)
    fig.tight_layout()
    return fig
