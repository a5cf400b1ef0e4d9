"""Gear selection for the 5-speed manual gearbox of the van (numpy only).

The vectorised backward model and the time-stepping forward model both use this
module. Each strategy therefore comes in two forms that share the same thresholds:
a vectorised function over a whole time array and a stateful per-step object.
Gear numbers are 1..n for an engaged gear and 0 for "disconnected": the lever in
neutral or the clutch pedal down, so no torque passes between motor and wheels.

Strategies
----------
:func:`parse_strategy` turns a strategy text into an object once (:class:`Prescribed`,
:class:`Schedule`, :class:`Optimal`, :class:`Fixed`). The object answers what both models ask of it
(:class:`GearStrategy`): the gear it plans from time alone (``planned``: the gear at the middle of a span,
the one definition of "the gear at time t"), the gears on whole traces (``select``, backward, given a
``TraceDemand``), a per-step chooser (``shifter``, forward, given a ``StepDemand``) and the gears whose
full-power law the catch-up follows (``repair_gears``). No model asks which strategy it has.

``nedc`` (:class:`Prescribed`)
    The gears the cycle prescribes by time, data that travel with the cycle
    (``Cycle.gears``, a :class:`PrescribedGears` of `twin.cycles`); the NEDC carries the gear use of
    UN ECE R83 Annex 4a (:data:`NEDC_GEARS`, read from ``twin/data/cycles/nedc_gears.csv``).
``schedule``
    Speed thresholds with hysteresis (:class:`ShiftSchedule`,
    :func:`schedule_gears_vectorised`, :class:`ScheduleShifter`).
``optimal``
    The feasible gear that needs the least battery power (:func:`optimal_gears`,
    :class:`OptimalShifter`), with :func:`feasible_kickdown` as a repair step.
``fixed:N``
    One gear throughout. :func:`parse_strategy` reads these names.

The prescribed tables are data of the cycles (`twin.cycles.prescribed`, re-exported here). Modules: `schedule` (shift
speeds with hysteresis), `optimal` (the least-power gear, kick-down), `strategy` (the parsed strategies).
"""

from twin.cycles.prescribed import (ECE_SEGMENTS, ECE_STARTS_S, EUDC_SEGMENTS, EUDC_START_S, NEDC_DURATION_S,
                                   NEDC_GEARS, PrescribedGears, nedc_gear_schedule, nedc_shift_windows)
from twin.gears.schedule import ScheduleShifter, ShiftSchedule, schedule_gears_vectorised
from twin.gears.optimal import OptimalShifter, feasible_kickdown, optimal_gears
from twin.gears.strategy import (GEAR_STRATEGIES, Fixed, GearStrategy, Optimal, Prescribed, Schedule,
                                 parse_strategy, resolve_strategy)

__all__ = [
    "ECE_SEGMENTS",
    "ECE_STARTS_S",
    "EUDC_SEGMENTS",
    "EUDC_START_S",
    "GEAR_STRATEGIES",
    "NEDC_DURATION_S",
    "OptimalShifter",
    "ScheduleShifter",
    "ShiftSchedule",
    "feasible_kickdown",
    "nedc_gear_schedule",
    "nedc_shift_windows",
    "optimal_gears",
    "GearStrategy",
    "Fixed",
    "NEDC_GEARS",
    "Optimal",
    "Prescribed",
    "PrescribedGears",
    "Schedule",
    "parse_strategy",
    "resolve_strategy",
    "schedule_gears_vectorised",
]
