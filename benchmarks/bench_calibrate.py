"""Benchmark of `twin calibrate`: 6 parameters fitted to 4 measured cycles with the backward model.

    python benchmarks/bench_calibrate.py [--repeat 3] [--profile]

Target (issue 11, 2-core CI machine): <= 10 s. The measured runs are made by the twin itself
(`twin.lab.synthetic`): NEDC, WLTC-1, WLTC-2 and WLTC-3b through the backward model under hidden parameters
(the six fitted keys moved by up to +/-25 % from the shipped van, seeded), logged at 10 Hz with the
default DAQ noise. The fit starts from the shipped van, as `twin calibrate` does. Prints the wall time of
reading the files and of the fit, as the command does them (medians of `--repeat`), the model evaluations
and the fit's time per evaluation, and the recovered against the hidden values. The measured speed is the
cycle's trace with sensor noise (the backward series holds interval means, a staircase); the noise in it
enters the model's acceleration, which is what keeps the recovery from being exact.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

import twin
from twin.lab import calibration
from twin.backward import run_backward
from twin.config import apply_overrides
from twin.lab.measured import read_measured
from twin.lab.synthetic import DEFAULT_NOISE, measured_frame, write_measured_csv
from twin.units import MPS_TO_KPH

CYCLES = ("nedc", "wltc1", "wltc2", "wltc3b")
KEYS = ("road_load.f0_n", "road_load.f2_n_per_mps2", "vehicle.mass_kg", "battery.internal_resistance_ohm",
        "driveline.gearbox_efficiency", "vehicle.mass_factor_motor_coef")
MAX_PERTURBATION = 0.25
TARGET_S = 10.0


def hidden_truth(seed: int = 11) -> dict[str, float]:
    """Each key moved by a seeded factor in 1 +/- 25 % (an efficiency kept below 1)."""
    base = twin.load_vehicle()
    rng = np.random.default_rng(seed)
    truth = {}
    for k in KEYS:
        x = calibration.get_dotted(base, k) * (1.0 + rng.uniform(-MAX_PERTURBATION, MAX_PERTURBATION))
        truth[k] = min(x, 0.99) if k.endswith("efficiency") else x
    return truth


def make_runs(folder: Path, truth: dict[str, float]) -> list[Path]:
    """The four measured runs under `truth` (10 Hz, default noise, one seed per run)."""
    hidden = apply_overrides(twin.load_vehicle(), [f"{k}={v!r}" for k, v in truth.items()])
    paths = []
    for i, name in enumerate(CYCLES):
        cyc = twin.load_cycle(name)
        res = run_backward(hidden, cyc, repair=False)
        df = measured_frame(res, rate_hz=10.0, seed=100 + i)
        # the speed the van did is the trace itself (the backward series holds interval means)
        rng = np.random.default_rng(200 + i)
        df["speed_kmh"] = np.maximum(np.interp(df["time_s"], cyc.time_s, cyc.speed_mps) * MPS_TO_KPH
                                     + rng.normal(0.0, DEFAULT_NOISE["speed_kmh"], len(df)), 0.0)
        path = folder / f"{name}_run.csv"
        write_measured_csv(df, path)
        paths.append(path)
    return paths


def fit(paths: list[Path]) -> tuple[dict, float, float]:
    """Read the runs and fit, as `twin calibrate` does: (the fit, seconds reading, seconds fitting)."""
    t0 = time.perf_counter()
    runs = [read_measured(p) for p in paths]
    base = twin.load_vehicle()
    t1 = time.perf_counter()
    result = calibration.calibrate(runs, [base] * len(runs), list(KEYS))
    return result, t1 - t0, time.perf_counter() - t1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--profile", action="store_true", help="print the 25 costliest functions of one fit")
    args = ap.parse_args()
    truth = hidden_truth()
    with tempfile.TemporaryDirectory() as tmp:
        paths = make_runs(Path(tmp), truth)
        if args.profile:
            prof = cProfile.Profile()
            prof.runcall(fit, paths)
            pstats.Stats(prof).sort_stats("tottime").print_stats(25)
        runs = [fit(paths) for _ in range(max(1, args.repeat))]
    result = runs[-1][0]
    t_read = statistics.median(r[1] for r in runs)
    t_fit = statistics.median(r[2] for r in runs)
    total = statistics.median(r[1] + r[2] for r in runs)
    n = result["n_evaluations"]
    print(f"calibrate {len(KEYS)} keys on {len(CYCLES)} runs ({', '.join(CYCLES)}; 10 Hz, "
          f"{result['n_residuals']} residuals), medians of {len(runs)}: {total:.2f} s (target <= {TARGET_S:g} s) "
          f"= reading {t_read:.2f} s + fit {t_fit:.2f} s")
    print(f"  {n} model evaluations (each: 4 backward runs), {1e3 * t_fit / n:.1f} ms of fit per evaluation; "
          f"{result['status']}")
    print(f"  {'key':<34} {'start':>11} {'true':>11} {'fitted':>11} {'error':>8} {'std. error':>10}")
    for k in KEYS:
        got, true = result["fitted"][k], truth[k]
        print(f"  {k:<34} {result['start'][k]:11.5g} {true:11.5g} {got:11.5g} {100 * (got / true - 1):+7.2f}% "
              f"{result['standard_error'][k]:10.3g}")
    for w in result["warnings"]:
        print(f"  warning: {w}")


if __name__ == "__main__":
    main()
