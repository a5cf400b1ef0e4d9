"""Shared fixtures."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def root() -> Path:
    """The checkout's root folder."""
    return ROOT


@pytest.fixture(scope="session")
def van_params():
    """The shipped GMTA-E1 parameters."""
    from twin.config import load_vehicle

    return load_vehicle(ROOT / "models" / "van" / "params.yaml")


@pytest.fixture()
def rng() -> np.random.Generator:
    """A seeded random generator (pass it explicitly, never seed numpy globally)."""
    return np.random.default_rng(0)


def write_cycle_csv(path: Path, time_s, speed_kmh) -> Path:
    """A user cycle file in the documented format."""
    lines = ["time_s,speed_kmh"] + [f"{t:g},{v:.6g}" for t, v in zip(time_s, speed_kmh)]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="session")
def pack(van_params):
    """Model constants (Tremblay) of the shipped pack."""
    from twin.components import build_components

    return build_components(van_params).battery


@pytest.fixture(scope="session")
def limits(van_params):
    """The shipped pack's limits (its parameter section)."""
    return van_params.battery


def pytest_terminal_summary(terminalreporter, exitstatus, config):  # noqa: ANN001, ANN201, ARG001
    """How many documented examples ran (tests/integration/test_examples.py), when that module ran."""
    import sys

    mod = next((m for name, m in sys.modules.items() if name.endswith("test_examples") and hasattr(m, "summary_lines")),
               None)
    lines = mod.summary_lines() if mod is not None else []
    if lines:
        terminalreporter.write_sep("-", "documented examples (README, docs/*.md, --help)")
        for line in lines:
            terminalreporter.write_line(line)
