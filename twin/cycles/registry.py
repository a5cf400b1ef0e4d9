"""The builtin cycles (package data in ``twin/data/cycles``, see the README there), their names and
aliases, the gears prescribed with them, and `load_cycle` for a name or a user CSV file."""

from __future__ import annotations

import dataclasses
import os
from functools import lru_cache
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any

from twin.cycles.prescribed import NEDC_GEARS, PrescribedGears
from twin.cycles.traces import Cycle, _parse_cycle_rows, _read_csv_file
from twin.errors import TwinInputError
from twin.units import MPS_TO_KPH

#: Builtin cycle names mapped to their CSV file in ``twin/data/cycles``.
BUILTIN_CYCLES: MappingProxyType[str, str] = MappingProxyType(
    {
        "nedc": "nedc.csv",
        "wltc1": "wltc_class1.csv",
        "wltc2": "wltc_class2.csv",
        "wltc3a": "wltc_class3a.csv",
        "wltc3b": "wltc_class3b.csv",
    }
)

#: Gears prescribed with a builtin cycle (data that travel with the cycle as ``Cycle.gears``).
BUILTIN_GEARS: MappingProxyType[str, PrescribedGears] = MappingProxyType({"nedc": NEDC_GEARS})

#: Alternative names accepted by :func:`load_cycle`, mapped to a key of ``BUILTIN_CYCLES``.
CYCLE_ALIASES: MappingProxyType[str, str] = MappingProxyType({"wltc3": "wltc3b"})

@lru_cache(maxsize=None)
def _load_builtin(name: str) -> Cycle:
    """Load (once) a builtin cycle from the package data; ``name`` is a BUILTIN_CYCLES key."""
    resource = resources.files("twin") / "data" / "cycles" / BUILTIN_CYCLES[name]
    source = f"builtin:{name}"
    with resource.open("r", encoding="utf-8", newline="") as fh:
        cycle = _parse_cycle_rows(fh, f"builtin cycle '{name}' ({BUILTIN_CYCLES[name]})", name, source)
    table = BUILTIN_GEARS.get(name)
    return dataclasses.replace(cycle, gears=table) if table is not None else cycle


def _valid_names_text() -> str:
    aliases = ", ".join(f"{a} (= {t})" for a, t in CYCLE_ALIASES.items())
    return f"{', '.join(BUILTIN_CYCLES)}, {aliases}"


def load_cycle(name_or_path: str | os.PathLike[str]) -> Cycle:
    """Load a builtin cycle by name or a user cycle from a CSV file.

    Args:
        name_or_path: A builtin name (case-insensitive: nedc, wltc1, wltc2,
            wltc3a, wltc3b, or the alias wltc3 = wltc3b), or the path of a CSV
            file in the format described in the module docstring. A name wins
            over a file of the same name in the working directory.

    Returns:
        The Cycle. Builtins are cached and shared (they are immutable); their
        ``source`` is 'builtin:<name>'. User cycles are named after the file
        stem and keep the path as ``source``. Time steps need not be uniform.

    Raises:
        TwinInputError: Unknown name, missing/unreadable file or bad contents.
    """
    if isinstance(name_or_path, str):
        key = name_or_path.strip().lower()
        key = CYCLE_ALIASES.get(key, key)
        if key in BUILTIN_CYCLES:
            return _load_builtin(key)
    path = Path(os.fspath(name_or_path))
    if path.exists():
        return _read_csv_file(path)
    text = str(path)
    looks_like_path = path.suffix != "" or os.sep in text or (os.altsep is not None and os.altsep in text)
    if looks_like_path:
        raise TwinInputError(
            f"cycle file '{path}': file not found (builtin cycles: {_valid_names_text()})"
        )
    raise TwinInputError(
        f"unknown cycle {text!r}: not a builtin cycle and no such file; "
        f"builtin cycles: {_valid_names_text()}"
    )


def list_cycles() -> list[dict[str, Any]]:
    """Summarise the builtin cycles.

    Returns:
        One dict per builtin cycle (aliases not repeated) with keys ``name``,
        ``duration_s``, ``distance_km``, ``max_speed_kmh``, ``mean_speed_kmh``
        (includes stops), ``phases`` (phase labels in time order, one per
        contiguous run, so a repeated phase appears twice) and ``aliases``
        (other names accepted by :func:`load_cycle`).
    """
    out: list[dict[str, Any]] = []
    for name in BUILTIN_CYCLES:
        cycle = _load_builtin(name)
        out.append(
            {
                "name": name,
                "duration_s": cycle.duration_s,
                "distance_km": cycle.distance_m / 1000.0,
                "max_speed_kmh": cycle.max_speed_mps * MPS_TO_KPH,
                "mean_speed_kmh": cycle.mean_speed_mps * MPS_TO_KPH,
                "phases": [p.label for p in cycle.phases()],
                "aliases": sorted(a for a, target in CYCLE_ALIASES.items() if target == name),
            }
        )
    return out
