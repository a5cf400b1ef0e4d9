"""Gear strategies, parsed once from their text into the objects the two models dispatch on."""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any, Final, TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from twin.errors import TwinInputError
from twin.cycles.prescribed import PrescribedGears

if TYPE_CHECKING:
    from twin.config import VehicleParams
    from twin.cycles import Cycle


# ---------------------------------------------------------------------------------------------
# Strategies: parsed once from their text into objects the models dispatch on

GEAR_STRATEGIES: Final[tuple[str, ...]] = ("auto", "nedc", "schedule", "optimal", "fixed:N")
"""Accepted strategy texts; N is a gear number. 'nedc' = the gears the cycle prescribes (R83 on NEDC)."""

_FIXED_RE = re.compile(r"^fixed:(\d+)$")


class GearStrategy:
    """A parsed gear strategy; `str()` gives the name the summaries report."""

    name: str = ""

    def __str__(self) -> str:
        return self.name


@dataclass(frozen=True, eq=False)
class Prescribed(GearStrategy):
    """The gears the cycle prescribes by time (`Cycle.gears`, e.g. R83 Annex 4a on the NEDC)."""

    table: PrescribedGears

    @property
    def name(self) -> str:  # type: ignore[override]
        return self.table.name

    def at(self, time_s: ArrayLike) -> np.ndarray:
        """The prescribed gear at each time."""
        return self.table.at(time_s)


@dataclass(frozen=True)
class Fixed(GearStrategy):
    """One gear throughout (neutral only at standstill)."""

    gear: int

    @property
    def name(self) -> str:  # type: ignore[override]
        return f"fixed:{self.gear}"


@dataclass(frozen=True)
class Schedule(GearStrategy):
    """Shift speeds with hysteresis (`ShiftSchedule` from the parameters) plus kick-down."""

    name = "schedule"


@dataclass(frozen=True)
class Optimal(GearStrategy):
    """The feasible gear with the least battery power, with a dwell time."""

    name = "optimal"


def parse_strategy(text: str | GearStrategy, cycle: Any, n_gears: int) -> GearStrategy:
    """Parse a gear-strategy text for a cycle, once.

    Args:
        text: 'auto', 'nedc', 'schedule', 'optimal' or 'fixed:N' (case and surrounding blanks ignored);
            a GearStrategy is returned as it is.
        cycle: the cycle to be driven; 'auto' and 'nedc' use its prescribed gears (`cycle.gears`).
        n_gears: forward gears available for 'fixed:N'.

    Returns:
        'auto' becomes Prescribed where the cycle prescribes gears and Schedule elsewhere.

    Raises:
        TwinInputError: an unknown text, 'fixed:N' with N outside 1..n_gears, or 'nedc' on a cycle
            without prescribed gears.
    """
    if isinstance(text, GearStrategy):
        return text
    valid = ", ".join(repr(s) for s in GEAR_STRATEGIES)
    if not isinstance(text, str):
        raise TwinInputError(f"gear strategy must be text, one of {valid}; got {text!r}")
    s = text.strip().lower()
    table = getattr(cycle, "gears", None)
    if s == "auto":
        return Prescribed(table) if table is not None else Schedule()
    if s == "nedc":
        if table is None:
            raise TwinInputError(f"gear strategy 'nedc' (prescribed gears, R83 on the NEDC) needs a cycle that "
                                 f"prescribes its gears, got cycle {getattr(cycle, 'name', cycle)!r}")
        return Prescribed(table)
    if s == "schedule":
        return Schedule()
    if s == "optimal":
        return Optimal()
    m = _FIXED_RE.match(s)
    if m is not None:
        n = int(m[1])
        if not 1 <= n <= n_gears:
            raise TwinInputError(f"gear strategy {text!r}: fixed gear must be 1..{n_gears}, got {n}")
        return Fixed(n)
    raise TwinInputError(f"unknown gear strategy {text!r}; valid: {valid} (N = 1..{n_gears})")


def resolve_strategy(p: VehicleParams, cycle: Cycle, strategy: str | GearStrategy | None) -> GearStrategy:
    """The gear strategy in force: the argument, else the parameter file's (`auto` resolved)."""
    return parse_strategy(strategy or p.gears.strategy, cycle, n_gears=len(p.driveline.gear_ratios))
