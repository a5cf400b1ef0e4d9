"""Python bytecodes and Python-level calls per forward control step, counted (not timed).

    python benchmarks/forward_step_count.py [--seconds 300]

A count does not depend on the machine's load, so it compares two commits on a busy VM where timings
cannot (run it in each tree, e.g. `PYTHONPATH=<tree> python benchmarks/forward_step_count.py`). It counts
`sys.settrace` opcode and call events over a forward run of the first `--seconds` of the NEDC (prescribed
gears: shifts, braking, neutral) minus a run of its first 10 s (the set-up), per control step. The time per
step still has to be measured on a quiet machine (`benchmarks/bench_forward.py`).
"""

from __future__ import annotations

import argparse
import sys

import twin
from twin.cycles import Cycle, load_cycle
from twin.forward import run_forward


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=int, default=300)
    args = ap.parse_args()
    p = twin.load_vehicle()
    nedc = load_cycle("nedc")

    def first(seconds: int) -> Cycle:
        return Cycle("nedc-part", nedc.time_s[:seconds + 1], nedc.speed_mps[:seconds + 1], gears=nedc.gears)

    counts = {"op": 0, "call": 0}

    def tracer(frame, event, arg):  # noqa: ANN001, ANN202
        if event == "call":
            counts["call"] += 1
            frame.f_trace_opcodes, frame.f_trace_lines = True, False
        elif event == "opcode":
            counts["op"] += 1
        return tracer

    def count(seconds: int) -> dict[str, int]:
        counts.update(op=0, call=0)
        sys.settrace(tracer)
        try:
            run_forward(p, first(seconds), record_trajectory=False)
        finally:
            sys.settrace(None)
        return dict(counts)

    run_forward(p, first(10), record_trajectory=False)  # warm-up: motor map, compiled scene
    short, long = count(10), count(args.seconds)
    n = round((args.seconds - 10) / p.simulation.control_dt_s)
    print(f"{twin.__file__}: per control step {(long['op'] - short['op']) / n:.1f} bytecodes, "
          f"{(long['call'] - short['call']) / n:.2f} Python calls ({n} steps)")


if __name__ == "__main__":
    main()
