"""Hand-offs of a twin run to other tools: `pybamm` (the pack's current per cell for PyBaMM, and a PyBaMM run
of it beside the twin)."""
