"""Driving cycles: target-speed traces, the builtin cycles, the gears prescribed with them, and the
unit-header CSV reader that cycle files and measured runs share.

Modules: `traces` (the `Cycle` and the user CSV format of a trace), `registry` (the builtin cycles in
``twin/data/cycles``, aliases, `load_cycle`, `list_cycles`), `prescribed` (gear tables that travel with a
cycle as data, the NEDC's from UN ECE R83 Annex 4a), `unit_csv` (the CSV reader: header with units, comments,
line numbers). This package imports nothing of the models or of `twin.gears`: the gear strategies read the
tables from here, not the other way round.
"""

from twin.cycles.prescribed import NEDC_GEARS, PrescribedGears
from twin.cycles.registry import BUILTIN_CYCLES, BUILTIN_GEARS, CYCLE_ALIASES, list_cycles, load_cycle
from twin.cycles.traces import Cycle, CyclePhase
from twin.limits import MAX_CYCLE_ROWS  # noqa: F401 - the limit the reader applies (`twin.limits`'s, read there)

__all__ = [
    "BUILTIN_CYCLES",
    "BUILTIN_GEARS",
    "CYCLE_ALIASES",
    "Cycle",
    "CyclePhase",
    "NEDC_GEARS",
    "PrescribedGears",
    "list_cycles",
    "load_cycle",
]
