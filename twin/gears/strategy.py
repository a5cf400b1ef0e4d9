"""Gear strategies, parsed once from their text into objects that answer what both models ask of them."""

from __future__ import annotations

import re
from dataclasses import dataclass
from collections.abc import Callable
from typing import Any, Final, Protocol, TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from twin.errors import TwinInputError
from twin.cycles.prescribed import PrescribedGears
from twin.gears.optimal import OptimalShifter, optimal_gears
from twin.gears.schedule import ScheduleShifter, ShiftSchedule, schedule_gears_vectorised

if TYPE_CHECKING:
    from twin.config import VehicleParams
    from twin.cycles import Cycle


# ---------------------------------------------------------------------------------------------
# Strategies: parsed once from their text into objects with the behaviour both models use

GEAR_STRATEGIES: Final[tuple[str, ...]] = ("auto", "nedc", "schedule", "optimal", "fixed:N")
"""Accepted strategy texts; N is a gear number. 'nedc' = the gears the cycle prescribes (R83 on NEDC)."""

_FIXED_RE = re.compile(r"^fixed:(\d+)$")


class TraceDemand(Protocol):
    """What the backward model offers a strategy choosing gears on whole traces (`GearStrategy.select`):
    arrays of the intervals' shape (k rows of final ratios, N intervals), and the physics it solves."""

    time_s: np.ndarray  # interval start times (N,)
    dt_s: np.ndarray  # interval lengths (N,)
    speed_mps: np.ndarray  # mean speed of each interval, (N,) or (k, N)
    shape: tuple[int, ...]  # (k, N)
    moving: np.ndarray  # (k, N): the van moves in the interval
    previous: tuple[np.ndarray, np.ndarray] | None  # (gears, same): an earlier choice and where its inputs were the same
    schedule: ShiftSchedule
    dwell_s: float  # gears.min_dwell_s
    margin_w: float  # gears.optimal_margin_w

    def rows(self, x: np.ndarray) -> np.ndarray: ...  # a per-interval (N,) array as (k, N)
    def by_gear(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...  # power, feasible, shortfall (n_gears, k, N)
    def kick_down(self, selected: np.ndarray) -> np.ndarray: ...  # where a gear cannot deliver, the nearest that can
    def finish(self, selected: np.ndarray, feasible: np.ndarray) -> np.ndarray: ...  # kick-down on `feasible`, 1 at rest


class StepDemand(Protocol):
    """What the forward model offers a strategy choosing a gear at each control step (`GearStrategy.shifter`)."""

    time_s: np.ndarray  # the control steps' start times (n,)
    dt_s: float  # control step
    shift_time_s: float  # gears.shift_time_s: the torque gap of a change
    standstill_mps: float  # gears.standstill_kph: below it the van waits in 1st gear
    schedule: ShiftSchedule
    dwell_s: float
    margin_w: float

    def by_gear(self, speed_mps: float, force_n: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


Shifter = Callable[[int, float, float], int]
"""Per-step gear choice of the forward model: (step index, speed [m/s], driver's force demand [N]) -> gear."""


class GearStrategy:
    """A parsed gear strategy; `str()` gives the name the summaries report.

    Each strategy answers what both models ask of it: the gear it plans from time alone (`planned`, the one
    definition of "the gear at time t"), the gears along whole traces (`select`, backward), the per-step
    choice (`shifter`, forward), and the full-power law of the catch-up where the van cannot follow
    (`repair_gears`, backward).
    """

    name: str = ""
    follows_plan: bool = False
    """True: the gear comes from time alone, and a change is made when the plan says (no dwell time)."""

    def __str__(self) -> str:
        return self.name

    def planned(self, start_s: ArrayLike, span_s: ArrayLike) -> np.ndarray | None:
        """The gear planned for each span [start, start + span] from time alone: the gear at the span's
        middle; None where the gear depends on the driving."""
        return None

    def repair_gears(self, start_s: ArrayLike, span_s: ArrayLike) -> np.ndarray | None:
        """The gear of each interval whose full-power law the catch-up follows; None: the best gear at
        each speed."""
        return self.planned(start_s, span_s)

    def select(self, demand: TraceDemand) -> np.ndarray:
        """Gears (0 = disconnected) on whole traces, shape `demand.shape`."""
        raise NotImplementedError

    def shifter(self, demand: StepDemand) -> Shifter:
        """A fresh per-step chooser for one forward run."""
        raise NotImplementedError


@dataclass(frozen=True, eq=False)
class Prescribed(GearStrategy):
    """The gears the cycle prescribes by time (`Cycle.gears`, e.g. R83 Annex 4a on the NEDC)."""

    table: PrescribedGears
    follows_plan = True

    @property
    def name(self) -> str:  # type: ignore[override]
        return self.table.name

    def at(self, time_s: ArrayLike) -> np.ndarray:
        """The prescribed gear at each time."""
        return self.table.at(time_s)

    def planned(self, start_s: ArrayLike, span_s: ArrayLike) -> np.ndarray:
        tab = self.table
        mid = np.asarray(start_s, dtype=float) + 0.5 * np.asarray(span_s, dtype=float)
        return tab.at(np.clip(mid, tab.starts_s[0], tab.end_s))  # beyond the table: its first / last gear

    def select(self, demand: TraceDemand) -> np.ndarray:
        if demand.previous is not None:  # prescribed by time alone
            return demand.previous[0]
        return demand.rows(self.planned(demand.time_s, demand.dt_s)).astype(int)

    def shifter(self, demand: StepDemand) -> Shifter:
        plan = self.planned(demand.time_s, demand.shift_time_s).tolist()

        def want(k: int, v: float, f: float) -> int:
            return plan[k]

        return want


@dataclass(frozen=True)
class Fixed(GearStrategy):
    """One gear throughout (neutral only at standstill in the backward model)."""

    gear: int
    follows_plan = True

    @property
    def name(self) -> str:  # type: ignore[override]
        return f"fixed:{self.gear}"

    def planned(self, start_s: ArrayLike, span_s: ArrayLike) -> np.ndarray:
        return np.full(np.shape(start_s), self.gear, dtype=np.int64)

    def select(self, demand: TraceDemand) -> np.ndarray:
        return np.where(demand.moving, self.gear, 0)

    def shifter(self, demand: StepDemand) -> Shifter:
        gear = self.gear

        def want(k: int, v: float, f: float) -> int:
            return gear

        return want


@dataclass(frozen=True)
class Schedule(GearStrategy):
    """Shift speeds with hysteresis (`ShiftSchedule` from the parameters) plus kick-down."""

    name = "schedule"

    def select(self, demand: TraceDemand) -> np.ndarray:
        # the scheduled gear, with kick-down: where it cannot deliver, the nearest gear that can
        return demand.kick_down(demand.rows(schedule_gears_vectorised(demand.speed_mps, demand.schedule)))

    def shifter(self, demand: StepDemand) -> Shifter:
        update = ScheduleShifter(demand.schedule).update

        def want(k: int, v: float, f: float) -> int:
            return update(v)

        return want


@dataclass(frozen=True)
class Optimal(GearStrategy):
    """The feasible gear with the least battery power, with a dwell time and a saving margin."""

    name = "optimal"

    def select(self, demand: TraceDemand) -> np.ndarray:
        power, feasible, short = demand.by_gear()
        # the same dwell and saving margin as the per-step form (one row at a time: the hold carries
        # along the trace, not across final ratios)
        hold = int(round(demand.dwell_s / float(np.median(demand.dt_s))))
        sel = np.stack([optimal_gears(power[:, k], feasible[:, k], shortfall_w_by_gear=short[:, k],
                                      hold_samples=hold, margin_w=demand.margin_w)
                        for k in range(demand.shape[0])])
        return demand.finish(sel, feasible)

    def shifter(self, demand: StepDemand) -> Shifter:
        shifter = OptimalShifter(dwell_s=demand.dwell_s, margin_w=demand.margin_w)
        by_gear, dt, v_still = demand.by_gear, demand.dt_s, demand.standstill_mps

        def want(k: int, v: float, f: float) -> int:
            if v < v_still:
                return 1
            power, feasible, short = by_gear(v, f)
            return int(shifter.update(power, feasible, dt, shortfall_w_by_gear=short))

        return want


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
