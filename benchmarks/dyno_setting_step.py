"""Does the simulated coast's step bias the dyno setting? `twin dyno-setting`'s procedure at the parameter
file's step and at finer ones, on the shipped dyno scene.

    python benchmarks/dyno_setting_step.py [--target 150,2,0.45] [--steps-ms 50,20,10,5] [--repeat 3]

Printed per step: the converged setting, its largest difference from the first step's setting at the
reference speeds [N], the apparent loss of the lossless scene (the speed-band fit's own bias: the largest
|L(v_j)| [N]), the number of corrections, and the median wall time of the whole procedure [s].
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

import twin
from twin.lab.dyno_setting import KEYS, dyno_setting, read_coefficients
from twin.units import KPH_TO_MPS


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target", default="150,2,0.45")
    ap.add_argument("--steps-ms", default="50,20,10,5")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    p0 = twin.load_vehicle()
    target, _ = read_coefficients(a.target, "--target", p0)
    first = None
    for ms in (float(x) for x in a.steps_ms.split(",")):
        dt = ms / 1000.0
        p = p0.replace(simulation=replace(p0.simulation, timestep_s=dt, control_dt_s=dt))
        walls = []
        for _ in range(a.repeat):
            t0 = time.perf_counter()
            res = dyno_setting(p, target, "dyno")
            walls.append(time.perf_counter() - t0)
        v = np.array([float(s) for s in res["iterations"][-1]["errors_n"]]) * KPH_TO_MPS

        def force(c: dict[str, float], v: np.ndarray = v) -> np.ndarray:
            return c[KEYS[0]] + c[KEYS[1]] * v + c[KEYS[2]] * v ** 2

        if first is None:
            first = force(res["set"])
        setting = ", ".join(f"{res['set'][k]:.5g}" for k in KEYS)
        print(f"step {ms:5.1f} ms: set {setting}; "
              f"max |set - set(first step)| {np.max(np.abs(force(res['set']) - first)):.3f} N; "
              f"apparent loss of the lossless scene max {np.max(np.abs(force(res['vehicle_loss']))):.3f} N; "
              f"{res['n_corrections']} correction(s); median {np.median(walls):.2f} s")


if __name__ == "__main__":
    main()
