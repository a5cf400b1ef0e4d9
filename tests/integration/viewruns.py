"""Saved run folders for the `twin view` and `twin export pybamm` tests (made once per module by the CLI)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from twin.cli import main

SHORT_CYCLE = (np.array([0.0, 4.0, 9.0, 14.0, 22.0, 30.0, 40.0]), np.array([0.0, 0.0, 100.0, 100.0, 50.0, 0.0, 0.0]))
"""40 s: standstill, 0 -> 100 km/h in 5 s (beyond the van: it falls behind from the first second of the
ramp), a hold, a stop."""


def make_run(folder: Path, cycle: str, *extra: str) -> Path:
    """`twin run dyno --cycle CYCLE --fr 4.3 --out FOLDER` (forward model)."""
    assert main(["run", "dyno", "--cycle", cycle, "--fr", "4.3", "--out", str(folder), "--json", *extra]) in (0, 4)
    return folder


def short_cycle_csv(path: Path) -> Path:
    """The SHORT_CYCLE as a CSV file."""
    t, v = SHORT_CYCLE
    path.write_text("time_s,speed_kmh\n" + "".join(f"{a:g},{b:g}\n" for a, b in zip(t, v, strict=True)))
    return path
