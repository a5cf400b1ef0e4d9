"""The backward (quasi-static) model: the speed trace is imposed, the powertrain is solved backwards.

Modules: `model` (the pipeline, single runs and ratio sweeps, summaries), `gear_choice` (what a parsed
strategy chooses gears on whole traces with), `trace_repair` (the full-power catch-up where the van cannot follow),
`arrays` (row views and gathers). The equations come from `twin.physics` through the shared
operating-point solver `twin.powertrain`; the battery profile is integrated by `twin.backward.battery_solver`.
"""

from twin.backward.model import SWEEP_BLOCK_SAMPLES, cycle_intervals, run_backward, sweep_backward

__all__ = ["SWEEP_BLOCK_SAMPLES", "cycle_intervals", "run_backward", "sweep_backward"]
