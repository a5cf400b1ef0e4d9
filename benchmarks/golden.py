"""Golden results: the figures a refactoring must not change (issue 10).

    python benchmarks/golden.py --check            # compare today's code with tests/golden/results.json
    python benchmarks/golden.py --write --force    # record them anew (only in a commit that says why)

What is recorded (the shipped van, both models, the five bundled cycles, final ratios 4.3 and 3.54):
battery energies, SOC at the end, every loss, the energy audit, the seconds the van cannot follow,
the drive-quality figures; the backward sweep optima; the top speeds; the grade study's means; the
`twin compare` rows. `tests/regression/test_golden.py` checks the same file with the tolerances below.

    python benchmarks/golden.py --spread           # measure how far the figures move on a perturbed van

The tolerances come from the spread measured across machines and perturbations (`MEASURED_SPREAD`),
per family of figures, never from one machine:
- "backward": the backward model and the studies built on it (deterministic numpy);
- "forward": the MuJoCo runs and everything derived from them (the `twin compare` chain).
The spread of a family is the largest relative difference (absolute for figures within `NEAR_ZERO` of 0,
such as the audit residuals) between (a) the machine that recorded the golden file and an AMD EPYC machine,
(b) OPENBLAS/OMP threads 1 and the default, and, for the forward family, (c) the same code with the van's
mass perturbed by +-1e-13 and 1e-12 relative (`PERTURBATIONS`: a difference of the size two CPUs'
floating point makes, which the forward figures showed as 2e-11 to 5e-11 under both (a) and (c)). The
backward family's response to (c) is its linear sensitivity to the mass (5e-12 for 1e-12), not rounding
noise, so (c) is not its spread; `--spread` still checks it against the tolerance.
The tolerance is `SAFETY` times the spread, rounded up to a power of ten. `--spread` measures (b) again
and fails when a family moves by more than its tolerance: a new amplification of rounding noise (a
threshold that a speed of 1e-14 m/s crosses, say) shows up there first; the test suite runs one
perturbation on a subset (`test_a_perturbed_van_stays_inside_the_golden_tolerance`).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / "tests" / "golden" / "results.json"
CYCLES = ("nedc", "wltc1", "wltc2", "wltc3a", "wltc3b")
RATIOS = (4.3, 3.54)

# Measured 2026-12-21 (`--spread` and the golden file against an AMD EPYC machine; see the docstring).
# The forward spread before the road-load fix of that day (CHANGELOG) was 8e-6 in the compare chain:
# the backward re-runs gave a speed of 1e-14 m/s the whole f0, so rounding noise flipped whole intervals.
MEASURED_SPREAD = {"backward": {"rel": 1.8e-13, "abs": 9.1e-13},
                   "forward": {"rel": 5.4e-11, "abs": 5.5e-11}}
SAFETY = 1000.0
NEAR_ZERO = 1e-2
PERTURBATIONS = (1e-13, -1e-13, 1e-12)


def _tolerance(spread: float) -> float:
    return 10.0 ** math.ceil(math.log10(SAFETY * spread))


REL_TOL = {fam: _tolerance(s["rel"]) for fam, s in MEASURED_SPREAD.items()}
ABS_TOL = {fam: _tolerance(s["abs"]) for fam, s in MEASURED_SPREAD.items()}
# summary entries that are not results (wall-clock time, paths, texts)
_SKIP = {"runtime_s", "scene", "warnings", "params_file", "source"}


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    """Numbers (and short strings) of a nested summary, as dotted keys."""
    out: dict[str, Any] = {}
    if isinstance(d, dict):
        for k, v in d.items():
            if k in _SKIP:
                continue
            out.update(_flat(v, f"{prefix}{k}."))
    elif isinstance(d, bool):
        out[prefix[:-1]] = d
    elif isinstance(d, (int, float, np.integer, np.floating)):
        out[prefix[:-1]] = float(d)
    elif isinstance(d, str):
        out[prefix[:-1]] = d
    return out


def perturbed(rel: float):  # noqa: ANN201
    """The shipped van with its mass moved by `rel` (relative): a rounding-size change of the inputs."""
    import twin

    p = twin.load_vehicle()
    return twin.config.apply_overrides(p, [f"vehicle.mass_kg={p.vehicle.mass_kg * (1.0 + rel)!r}"]) if rel else p


def family(key: str) -> str:
    """The tolerance family of a golden entry ('backward/nedc/4.3', 'studies/...', 'compare/...')."""
    return "backward" if key.startswith(("backward", "studies")) else "forward"


def cycle_runs(models: tuple[str, ...] = ("backward", "forward"), cycles: tuple[str, ...] = CYCLES,
               ratios: tuple[float, ...] = RATIOS, rel: float = 0.0) -> dict[str, dict[str, Any]]:
    import twin
    from twin.studies import run_model

    base = perturbed(rel)
    out = {}
    for name in cycles:
        cyc = twin.load_cycle(name)
        for fr in ratios:
            p = base.with_final_ratio(fr)
            for model in models:
                out[f"{model}/{name}/{fr:g}"] = _flat(run_model(model, p, cyc).summary)
    return out


def studies(rel: float = 0.0) -> dict[str, Any]:
    import twin
    from twin.studies import grades, sweep, topspeed

    p = perturbed(rel)
    cyc = [twin.load_cycle(n) for n in ("nedc", "wltc2", "wltc3b")]
    frs = np.round(np.arange(2.5, 5.0 + 1e-9, 0.05), 12)
    sw = sweep.run_sweep(p, cyc, frs)
    optima = {n: {"optimum_fr": c["optimum_fr"], "consumption_wh_per_km":
                  min(pt["consumption_wh_per_km"] for pt in c["points"])} for n, c in sw["cycles"].items()}
    top = topspeed.run_topspeed(p, list(RATIOS))
    tops = {f"{g['fr']:g}/{g['gear']}": {"loaded_kmh": g["top_speed_loaded_kmh"],
                                          "unloaded_kmh": g["top_speed_unloaded_kmh"]} for g in top["gears"]}
    gr = grades.run_grades(p, twin.load_cycle("wltc3b"), list(RATIOS), 80, 1, "paper")
    gmeans = {f"{r['fr']:g}": {"energy_battery_net_wh_mean": r["energy_battery_net_wh"]["mean"],
                               "consumption_wh_per_km_mean": r["consumption_wh_per_km"]["mean"]}
              for r in gr["per_ratio"]}
    gmeans["saving_pct_mean"] = gr["savings"][0]["saving_pct"]["mean"]
    return {"sweep_optima": optima, "top_speeds": tops, "grades_wltc3b": gmeans}


def compare_rows(cycles: tuple[str, ...] = ("nedc", "wltc1", "wltc3b"), rel: float = 0.0) -> dict[str, Any]:
    import twin
    from twin.studies.compare import run_compare

    p = perturbed(rel)
    out = {}
    for name in cycles:
        res = run_compare(p, twin.load_cycle(name))
        out[name] = {"difference_wh": res["difference_wh"],
                     **{f"chain.{k}": v for k, v in res["chain_wh"].items()}}
    return out


def record(rel: float = 0.0) -> dict[str, Any]:
    return {"runs": cycle_runs(rel=rel), "studies": studies(rel), "compare": compare_rows(rel=rel)}


def differences(golden: dict[str, Any], now: dict[str, Any], rel_tol: float, where: str = "",
                abs_tol: float = 1e-12) -> list[str]:
    """Entries of `golden` that `now` misses or changes beyond `rel_tol` (relative) and `abs_tol`."""
    bad = []
    for k, g in golden.items():
        path = f"{where}{k}"
        if k not in now:
            bad.append(f"{path}: missing")
            continue
        v = now[k]
        if isinstance(g, dict):
            bad += (differences(g, v, rel_tol, path + "/", abs_tol) if isinstance(v, dict)
                    else [f"{path}: not a dict"])
        elif isinstance(g, str) or isinstance(g, bool) or g is None:
            if g != v:
                bad.append(f"{path}: {g!r} -> {v!r}")
        else:
            if not (isinstance(v, (int, float)) and (math.isclose(g, v, rel_tol=rel_tol, abs_tol=abs_tol)
                                                     or (math.isnan(g) and math.isnan(v)))):
                bad.append(f"{path}: {g!r} -> {v!r}")
    return bad


def check(golden: dict[str, Any], now: dict[str, Any]) -> list[str]:
    """Every entry of a golden record (any of its sections) against `now`, each with its family's tolerance."""
    bad = []
    for section in ("runs", "compare"):
        for key, g in golden.get(section, {}).items():
            fam = family(key if section == "runs" else "compare")
            bad += differences(g, now.get(section, {}).get(key, {}), REL_TOL[fam], f"{section}/{key}: ", ABS_TOL[fam])
    if "studies" in golden:
        bad += differences(golden["studies"], now.get("studies", {}), REL_TOL["backward"], "studies/",
                           ABS_TOL["backward"])
    return bad


def spread(a: dict[str, Any], b: dict[str, Any]) -> dict[str, dict[str, tuple[float, str]]]:
    """Per family, the largest relative difference (absolute within NEAR_ZERO of 0) of b against a."""
    out = {fam: {"rel": (0.0, ""), "abs": (0.0, "")} for fam in MEASURED_SPREAD}

    def walk(x: Any, y: Any, path: str, fam: str) -> None:
        if isinstance(x, dict):
            for k, v in x.items():
                walk(v, y[k], f"{path}/{k}", fam)
        elif isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x):
            d = abs(y - x)
            kind, val = ("abs", d) if abs(x) < NEAR_ZERO else ("rel", d / abs(x))
            if val > out[fam][kind][0]:
                out[fam][kind] = (val, path)

    for section in a:
        for k in a[section]:
            fam = "forward" if section == "compare" else family(k if section == "runs" else "studies")
            walk(a[section][k], b[section][k], f"{section}/{k}", fam)
    return out


def measure_spread() -> int:
    """Run the golden set unperturbed and at each of PERTURBATIONS; print each family's spread and the
    tolerance it would imply; 1 when a family moves by more than its tolerance."""
    base = record()
    worst = {fam: {"rel": (0.0, ""), "abs": (0.0, "")} for fam in MEASURED_SPREAD}
    for rel in PERTURBATIONS:
        s = spread(base, record(rel))
        for fam, kinds in s.items():
            for kind, v in kinds.items():
                worst[fam][kind] = max(worst[fam][kind], v)
        print(f"mass x (1 {rel:+g}): " + "; ".join(f"{fam} rel {k['rel'][0]:.2e} abs {k['abs'][0]:.2e}"
                                                   for fam, k in s.items()))
    ok = True
    for fam, kinds in worst.items():
        for kind, (val, where) in kinds.items():
            tol = (REL_TOL if kind == "rel" else ABS_TOL)[fam]
            ok &= val <= tol
            print(f"{fam:8s} {kind}: spread {val:.2e} (at {where or '-'}), recorded {MEASURED_SPREAD[fam][kind]:.2e}, "
                  f"tolerance {tol:.0e}{'' if val <= tol else '  EXCEEDED'}")
    return 0 if ok else 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="record the golden file")
    ap.add_argument("--force", action="store_true", help="overwrite an existing golden file")
    ap.add_argument("--check", action="store_true", help="compare with the golden file")
    ap.add_argument("--spread", action="store_true",
                    help="measure each family's spread under the perturbations and check it against its tolerance")
    args = ap.parse_args()
    if args.spread:
        return measure_spread()
    now = record()
    if args.write:
        if GOLDEN.exists() and not args.force:
            print(f"{GOLDEN} exists (use --force)", file=sys.stderr)
            return 2
        GOLDEN.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=GOLDEN.parent, prefix=".results.", suffix=".json")
        with os.fdopen(fd, "w") as f:
            json.dump(now, f, indent=1, sort_keys=True)
            f.write("\n")
        os.replace(tmp, GOLDEN)
        print(f"wrote {GOLDEN}")
    if args.check:
        bad = check(json.loads(GOLDEN.read_text()), now)
        print("\n".join(bad) if bad else "golden results match")
        return 1 if bad else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
