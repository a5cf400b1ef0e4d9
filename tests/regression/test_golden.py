"""Golden results (issue 10): today's figures against `tests/golden/results.json`.

Each figure is checked with its family's tolerance (`benchmarks/golden.py`: `REL_TOL`, `ABS_TOL`): the
backward model and its studies (deterministic numpy) to 1e-9, the forward MuJoCo runs and the
`twin compare` chain built on them to 1e-7 relative (1e-7 absolute within 0.01 of zero). Both are 1000
times the spread measured across two machines and under rounding-size perturbations of the van, rounded
up to a power of ten (`MEASURED_SPREAD`; `python benchmarks/golden.py --spread` measures it again). A
tolerance taken from one machine failed on the next (1e-6 against a 4e-6 cross-CPU difference of the
compare chain, since fixed at its cause).

A change on purpose is a named bug fix in `models/van/CHANGELOG.md`, and the golden file is re-recorded in
the same commit with `python benchmarks/golden.py --write --force`.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("golden", ROOT / "benchmarks" / "golden.py")
golden = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(golden)
RECORDED = json.loads(golden.GOLDEN.read_text())


def _check(recorded: dict, now: dict) -> None:
    bad = golden.check(recorded, now)
    assert not bad, f"{len(bad)} golden figures changed:\n" + "\n".join(bad[:40])


def _runs(model: str) -> dict:
    return {k: v for k, v in RECORDED["runs"].items() if k.startswith(f"{model}/")}


def test_backward_cycle_runs_match_the_golden_file():
    recorded = _runs("backward")
    assert len(recorded) == 10
    _check({"runs": recorded}, {"runs": golden.cycle_runs(models=("backward",))})


@pytest.mark.slow
def test_forward_cycle_runs_match_the_golden_file():
    recorded = _runs("forward")
    assert len(recorded) == 10
    _check({"runs": recorded}, {"runs": golden.cycle_runs(models=("forward",))})


def test_studies_match_the_golden_file():
    _check({"studies": RECORDED["studies"]}, {"studies": golden.studies()})


@pytest.mark.slow
def test_compare_rows_match_the_golden_file():
    _check({"compare": RECORDED["compare"]}, {"compare": golden.compare_rows()})


@pytest.mark.slow
def test_a_perturbed_van_stays_inside_the_golden_tolerance():
    """A rounding-size change of the inputs (mass x (1 + 1e-12), what another CPU's floating point does
    to a run) keeps the forward runs and the compare chain inside the golden tolerance. The chain
    failed this before its fix (8e-6 against 1e-7): a new amplification of rounding noise fails here on
    every machine, not only on the next CPU."""
    rel = golden.PERTURBATIONS[-1]
    cycles = ("nedc", "wltc1")
    now = {"runs": golden.cycle_runs(models=("forward",), cycles=cycles, ratios=(4.3,), rel=rel),
           "compare": golden.compare_rows(cycles=("wltc1",), rel=rel)}
    recorded = {"runs": {k: RECORDED["runs"][k] for k in now["runs"]},
                "compare": {k: RECORDED["compare"][k] for k in now["compare"]}}
    assert len(recorded["runs"]) == 2
    _check(recorded, now)


def test_the_tolerances_are_the_measured_spread_times_the_safety_factor():
    """The tolerance rule itself (a hand computation): 1000 x 5.4e-11 = 5.4e-8 -> 1e-7; 1000 x 1.8e-13 -> 1e-9."""
    assert golden.REL_TOL == {"backward": 1e-9, "forward": 1e-7}
    assert golden.ABS_TOL == {"backward": 1e-9, "forward": 1e-7}
    assert golden.check({"runs": {"forward/x/4.3": {"e": 1000.0}}}, {"runs": {"forward/x/4.3": {"e": 1000.00009}}}) == []
    assert golden.check({"runs": {"forward/x/4.3": {"e": 1000.0}}}, {"runs": {"forward/x/4.3": {"e": 1000.0002}}})
    assert golden.check({"runs": {"backward/x/4.3": {"e": 1000.0}}}, {"runs": {"backward/x/4.3": {"e": 1000.000002}}})
