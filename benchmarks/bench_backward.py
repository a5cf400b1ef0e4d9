"""Benchmark of the backward model: run time per cycle and a 100-ratio x 3-cycle sweep.

    python benchmarks/bench_backward.py [--repeat 50]

Targets (2-core CI machine): <= 1 ms per WLTC cycle, <= 0.2 s for the sweep. Prints the median of
repeated runs (after a warm-up run that reads the motor map): per cycle the run as the CLI does it, and
the same run without the full-power catch-up (`repair=False`: the reference trace, torque capped), which
is the cost of the plain pipeline. The first line gives the machine's own scale: the median time of one
numpy addition and of one `np.exp` on 1800 samples (the VM's speed varies from day to day; a backward
run is some 1000-2000 of those calls).
"""

from __future__ import annotations

import argparse

import numpy as np

import twin
from twin.backward import sweep_backward

from timing import times_s  # benchmarks/timing.py (the script's folder is on sys.path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=50)
    args = ap.parse_args()
    p = twin.load_vehicle()
    x, y, out = np.linspace(0.0, 1.0, 1800), np.linspace(1.0, 2.0, 1800), np.empty(1800)
    t_add = times_s(lambda: np.add(x, y, out=out), 2000)[0]
    t_exp = times_s(lambda: np.exp(x, out=out), 2000)[0]
    print(f"numpy on 1800 samples: add {t_add * 1e6:.2f} us, exp {t_exp * 1e6:.2f} us")
    print(f"{'cycle':<8} {'run [ms]':>9} {'no catch-up [ms]':>17}  (medians of {args.repeat})")
    for name in ("nedc", "wltc1", "wltc2", "wltc3a", "wltc3b"):
        cyc = twin.load_cycle(name)
        t = times_s(lambda: twin.run_backward(p, cyc), args.repeat)[0]
        t_plain = times_s(lambda: twin.run_backward(p, cyc, repair=False), args.repeat)[0]
        print(f"{name:<8} {t * 1e3:>9.3f} {t_plain * 1e3:>17.3f}")
    frs = np.linspace(3.0, 5.0, 100)
    cycles = [twin.load_cycle(n) for n in ("nedc", "wltc2", "wltc3b")]
    t = times_s(lambda: [sweep_backward(p, c, frs) for c in cycles], max(3, args.repeat // 10))[0]
    print(f"sweep 100 final ratios x 3 cycles (nedc, wltc2, wltc3b): {t:.3f} s (target <= 0.2 s)")


if __name__ == "__main__":
    main()
