"""Cycle traces: the `Cycle` and the user CSV format of a speed trace.

A :class:`Cycle` is an immutable speed-versus-time trace (SI units inside: seconds,
metres per second) with an optional road grade and optional phase labels. Cycles
come from two places:

* the builtin regulatory cycles shipped as package data in ``twin/data/cycles``
  (NEDC and WLTC classes 1, 2, 3a, 3b; see the README there for provenance), and
* user CSV files, read by :func:`load_cycle`.

The time grid does not have to be uniform: every sample carries its own time stamp
and everything in this module (distance, phases, interpolation) works with the
actual stamps. Use :meth:`Cycle.resample` to get a uniform grid when one is needed.

User CSV format
---------------
One header row, then one row per sample; lines whose first cell starts with ``#``
are comments and blank lines are skipped. Header names are case-insensitive and
must carry their units:

* time (required): ``time_s`` or ``t_s`` -- seconds, >= 0, strictly increasing;
* speed (required, exactly one): ``speed_kmh``, ``speed_kph`` (km/h) or
  ``speed_mps``, ``speed_m_s`` (m/s) -- >= 0;
* grade (optional, at most one): ``grade_pct`` (percent), ``grade`` (rise/run
  fraction) or ``grade_rad`` (slope angle in radians, converted with tan);
  |grade| must not exceed 1 (100 %, 45 degrees);
* ``phase`` (optional): free-text phase label per sample.

Any other columns are ignored. Every problem raises :class:`~twin.errors.TwinInputError`
whose message names the file, and where it applies the column and the line.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np

from twin import limits
from twin.cycles.prescribed import PrescribedGears
from twin.cycles.unit_csv import parse_number, pick_column, read_unit_table
from twin.errors import TwinInputError
from twin.limits import MAX_CYCLE_FILE_BYTES, MAX_CYCLE_STEP_S
from twin.units import MPS_TO_KPH

_TIME_COLUMNS_S: tuple[str, ...] = ("time_s", "t_s")
#: Speed column name -> factor that turns the column's unit into m/s (as a divisor).
_SPEED_COLUMNS: MappingProxyType[str, float] = MappingProxyType(
    {"speed_kmh": MPS_TO_KPH, "speed_kph": MPS_TO_KPH, "speed_mps": 1.0, "speed_m_s": 1.0}
)
_GRADE_COLUMNS: tuple[str, ...] = ("grade_pct", "grade", "grade_rad")
_PHASE_COLUMN = "phase"
_MAX_ABS_GRADE = 1.0  # rise/run; 100 % = 45 degrees
_GRADE_TOLERANCE = 1e-12  # lets tan(pi/4) = 0.9999999999999999 and 100.0 % through


class CyclePhase(NamedTuple):
    """One contiguous phase of a cycle, as returned by :meth:`Cycle.phases`.

    Attributes:
        label: Phase label ('' when the cycle carries no labels).
        t_start_s: Start time of the phase, s (the end of the previous phase).
        t_end_s: End time of the phase, s (the last sample carrying this label).
        distance_m: Distance driven within the phase, m (trapezoidal).
    """

    label: str
    t_start_s: float
    t_end_s: float
    distance_m: float


def _frozen_float_array(values: Any, what: str, owner: str, scalar_len: int | None = None) -> np.ndarray:
    """Copy ``values`` to a read-only 1-D float64 array, or raise TwinInputError.

    With ``scalar_len`` set, a single number is repeated to that length.
    """
    try:
        arr = np.array(values, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise TwinInputError(f"{owner}: {what} is not numeric ({exc})") from None
    if arr.ndim == 0 and scalar_len is not None:
        arr = np.full(scalar_len, float(arr))
    if arr.ndim != 1:
        raise TwinInputError(f"{owner}: {what} must be one-dimensional, got shape {arr.shape}")
    arr.flags.writeable = False
    return arr


def _trapezoid_m(time_s: np.ndarray, speed_mps: np.ndarray) -> float:
    """Trapezoidal integral of speed over time (works for non-uniform steps)."""
    if time_s.size < 2:
        return 0.0
    return float(np.sum(0.5 * (speed_mps[1:] + speed_mps[:-1]) * np.diff(time_s)))


@dataclasses.dataclass(frozen=True, eq=False, repr=False)
class Cycle:
    """An immutable driving cycle: target speed (and grade) against time.

    The time grid may be non-uniform; all derived quantities use the real time
    stamps. Samples are joined by straight lines (linear interpolation), as
    GTR 15 does for the drive trace.

    Arrays are copied to float64 and made read-only on construction. The
    constructor validates its inputs and raises TwinInputError on bad data.

    Attributes:
        name: Short name, e.g. 'wltc3b' or the CSV file's stem.
        time_s: Sample times, s; strictly increasing, first value >= 0.
        speed_mps: Target speed at each sample, m/s; >= 0.
        grade: Road grade at each sample as rise/run (tan of the slope angle);
            zeros when absent (``None`` on construction means zeros).
        phase: One phase label per sample; '' where absent (an empty tuple on
            construction means all '').
        source: Where the cycle came from: a file path or 'builtin:<name>'.
        gears: The gears the cycle prescribes by time (R83 Annex 4a on the NEDC), or None;
            the 'auto' gear strategy drives them where they exist.
    """

    name: str
    time_s: np.ndarray
    speed_mps: np.ndarray
    grade: np.ndarray | None = None
    phase: tuple[str, ...] = ()
    source: str = ""
    gears: PrescribedGears | None = None

    def __post_init__(self) -> None:
        owner = f"cycle '{self.name}'"
        time_s = _frozen_float_array(self.time_s, "time_s", owner)
        speed_mps = _frozen_float_array(self.speed_mps, "speed_mps", owner)
        n = time_s.size
        if n < 2:
            raise TwinInputError(f"{owner}: needs at least 2 samples, got {n}")
        if speed_mps.size != n:
            raise TwinInputError(f"{owner}: speed_mps has {speed_mps.size} samples, time_s has {n}")
        if self.grade is None:
            grade = np.zeros(n)
            grade.flags.writeable = False
        else:
            grade = _frozen_float_array(self.grade, "grade", owner, scalar_len=n)
            if grade.size != n:
                raise TwinInputError(f"{owner}: grade has {grade.size} samples, time_s has {n}")
        phase = tuple(str(p) for p in self.phase) if len(self.phase) else ("",) * n
        if len(phase) != n:
            raise TwinInputError(f"{owner}: phase has {len(phase)} labels, time_s has {n}")

        for arr, label in ((time_s, "time_s"), (speed_mps, "speed_mps"), (grade, "grade")):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise TwinInputError(f"{owner}: {label} has a non-finite value at index {bad[0]}")
        if n > limits.MAX_CYCLE_ROWS:
            raise TwinInputError(f"{owner}: {n} samples, more than the limit of {limits.MAX_CYCLE_ROWS}")
        if time_s[0] < 0.0:
            raise TwinInputError(f"{owner}: time_s starts at {time_s[0]:g} s; times must be >= 0")
        steps = np.flatnonzero(np.diff(time_s) <= 0.0)
        if steps.size:
            i = int(steps[0]) + 1
            raise TwinInputError(
                f"{owner}: time_s not strictly increasing at index {i} "
                f"({time_s[i]:g} s after {time_s[i - 1]:g} s)"
            )
        coarse = np.flatnonzero(np.diff(time_s) > MAX_CYCLE_STEP_S + 1e-9)
        if coarse.size:  # the models hold speed and state constant over a step; minutes are no cycle
            i = int(coarse[0]) + 1
            raise TwinInputError(
                f"{owner}: time step of {time_s[i] - time_s[i - 1]:g} s at index {i} ({time_s[i - 1]:g} -> "
                f"{time_s[i]:g} s); steps may be at most {MAX_CYCLE_STEP_S:g} s (resample the trace)"
            )
        neg = np.flatnonzero(speed_mps < 0.0)
        if neg.size:
            raise TwinInputError(
                f"{owner}: negative speed {speed_mps[neg[0]]:g} m/s at index {neg[0]}"
            )
        steep = np.flatnonzero(np.abs(grade) > _MAX_ABS_GRADE + _GRADE_TOLERANCE)
        if steep.size:
            raise TwinInputError(
                f"{owner}: grade {grade[steep[0]]:g} at index {steep[0]} exceeds the limit "
                f"|grade| <= 1 (100 %)"
            )

        object.__setattr__(self, "time_s", time_s)
        object.__setattr__(self, "speed_mps", speed_mps)
        object.__setattr__(self, "grade", grade)
        object.__setattr__(self, "phase", phase)

    # ----------------------------------------------------------------- dunder
    def __repr__(self) -> str:
        return (
            f"Cycle(name={self.name!r}, samples={len(self)}, duration_s={self.duration_s:g}, "
            f"distance_m={self.distance_m:.1f}, source={self.source!r})"
        )

    def __len__(self) -> int:
        return int(self.time_s.size)

    def __eq__(self, other: object) -> bool:
        """Exact equality of every field (arrays compared element by element)."""
        if not isinstance(other, Cycle):
            return NotImplemented
        return (
            self.name == other.name
            and self.source == other.source
            and self.phase == other.phase
            and np.array_equal(self.time_s, other.time_s)
            and np.array_equal(self.speed_mps, other.speed_mps)
            and np.array_equal(self.grade, other.grade)
        )

    __hash__ = None  # type: ignore[assignment]  # holds arrays: not hashable

    # ------------------------------------------------------------- properties
    @property
    def duration_s(self) -> float:
        """Time from the first to the last sample, s."""
        return float(self.time_s[-1] - self.time_s[0])

    @property
    def distance_m(self) -> float:
        """Distance of the whole trace, m (trapezoidal integral of speed)."""
        return _trapezoid_m(self.time_s, self.speed_mps)

    @property
    def max_speed_mps(self) -> float:
        """Highest target speed, m/s."""
        return float(self.speed_mps.max())

    @property
    def mean_speed_mps(self) -> float:
        """Mean speed including stops, m/s (distance / duration)."""
        return self.distance_m / self.duration_s

    @property
    def speed_kph(self) -> np.ndarray:
        """Target speed at each sample in km/h (read-only array)."""
        out = self.speed_mps * MPS_TO_KPH
        out.flags.writeable = False
        return out

    # ---------------------------------------------------------------- methods
    def phases(self) -> list[CyclePhase]:
        """Split the cycle into its contiguous phases.

        A phase is a run of consecutive samples with the same label. The
        boundary convention of the builtin data applies: the sample at a
        boundary carries the label of the phase that *ends* there, and the next
        phase starts at that same instant. So for WLTC the phases span
        0-589, 589-1022, 1022-1477 and 1477-1800 s, their durations add up to
        the cycle duration and their distances to the cycle distance. A label
        that comes back later (class 1's second Low) gives a second entry.

        Returns:
            One :class:`CyclePhase` (label, t_start_s, t_end_s, distance_m) per
            run of labels, in time order. A cycle without labels gives a single
            entry labelled ''.
        """
        out: list[CyclePhase] = []
        labels = self.phase
        n = len(labels)
        start_idx = 0
        run_begin = 0
        for i in range(1, n + 1):
            if i < n and labels[i] == labels[run_begin]:
                continue
            end_idx = i - 1
            t = self.time_s[start_idx:end_idx + 1]
            v = self.speed_mps[start_idx:end_idx + 1]
            out.append(
                CyclePhase(
                    label=labels[run_begin],
                    t_start_s=float(self.time_s[start_idx]),
                    t_end_s=float(self.time_s[end_idx]),
                    distance_m=_trapezoid_m(t, v),
                )
            )
            start_idx = end_idx
            run_begin = i
        return out

    def with_grade(self, grade: Sequence[float] | np.ndarray | float) -> Cycle:
        """Return a copy of the cycle with a new road grade.

        Args:
            grade: Rise/run fraction (tan of the slope angle), one value per
                sample or a single value for the whole cycle. |grade| <= 1.

        Returns:
            A new Cycle; this one is unchanged.

        Raises:
            TwinInputError: Wrong length, non-finite or too steep grade.
        """
        return dataclasses.replace(self, grade=grade)

    def resample(self, dt_s: float) -> Cycle:
        """Return the cycle linearly interpolated on a uniform time grid.

        The grid runs from the first sample time in steps of ``dt_s``; the last
        grid point is the last one not later than the final sample time (the
        original end is hit exactly when the duration is a multiple of
        ``dt_s``). Speed and grade are interpolated linearly; each grid point
        takes the phase label of the nearest original sample at or before it,
        so points just after a boundary sample still carry the label of the
        phase that ended there.

        Args:
            dt_s: Time step of the new grid, s; > 0 and <= the cycle duration.

        Returns:
            A new Cycle with the same name and source.

        Raises:
            TwinInputError: Non-positive, non-finite or too large ``dt_s``.
        """
        try:
            dt = float(dt_s)
        except (TypeError, ValueError):
            raise TwinInputError(f"cycle '{self.name}': resample step {dt_s!r} is not a number") from None
        if not math.isfinite(dt) or dt <= 0.0:
            raise TwinInputError(f"cycle '{self.name}': resample step must be > 0 s, got {dt_s!r}")
        duration_s = self.duration_s
        if dt > duration_s:
            raise TwinInputError(
                f"cycle '{self.name}': resample step {dt:g} s is longer than the cycle ({duration_s:g} s)"
            )
        n_steps = int(math.floor(duration_s / dt + 1e-9))
        time_s = self.time_s[0] + np.arange(n_steps + 1, dtype=np.float64) * dt
        if abs(time_s[-1] - self.time_s[-1]) <= 1e-9 * max(1.0, abs(self.time_s[-1])):
            time_s[-1] = self.time_s[-1]  # remove float noise at the end point
        time_s = np.minimum(time_s, self.time_s[-1])
        speed_mps = np.interp(time_s, self.time_s, self.speed_mps)
        grade = np.interp(time_s, self.time_s, self.grade)
        # Nearest previous sample; the small shift keeps k*dt landing a hair
        # before an original sample from picking the sample before it.
        prev_idx = np.searchsorted(self.time_s, time_s + 1e-9 * dt, side="right") - 1
        prev_idx = np.clip(prev_idx, 0, len(self) - 1)
        phase = tuple(self.phase[i] for i in prev_idx)
        return Cycle(
            name=self.name, time_s=time_s, speed_mps=speed_mps, grade=grade, phase=phase, source=self.source,
            gears=self.gears,
        )


# ------------------------------------------------------------------- CSV reader
def _parse_cycle_rows(rows: Iterable[str], where: str, name: str, source: str) -> Cycle:
    """Build a Cycle from CSV text lines (read by the shared unit-header reader, `twin.cycles.unit_csv`).

    Args:
        rows: The file's lines (an open text file will do).
        where: Prefix for error messages, e.g. "cycle file 'x.csv'".
        name: Name for the cycle.
        source: Source string for the cycle.

    Returns:
        The validated Cycle.

    Raises:
        TwinInputError: On any format or value problem.
    """
    table = read_unit_table(rows, where, max_rows=limits.MAX_CYCLE_ROWS)
    header = table.header
    found = ", ".join(repr(h) for h in header)
    col_time = pick_column(header, _TIME_COLUMNS_S, "time", where)
    if col_time is None:
        raise TwinInputError(f"{where}: missing time column; found columns {found}; "
                             f"accepted time columns: {', '.join(_TIME_COLUMNS_S)}")
    col_speed = pick_column(header, _SPEED_COLUMNS, "speed", where)
    if col_speed is None:
        raise TwinInputError(f"{where}: missing speed column; found columns {found}; "
                             f"accepted speed columns: {', '.join(_SPEED_COLUMNS)}")
    col_grade = pick_column(header, _GRADE_COLUMNS, "grade", where)
    i_time, i_speed = header.index(col_time), header.index(col_speed)
    i_grade = header.index(col_grade) if col_grade is not None else None
    i_phase = header.index(_PHASE_COLUMN) if _PHASE_COLUMN in header else -1
    time_s: list[float] = []
    speed_raw: list[float] = []
    grade_raw: list[float] = []
    phase: list[str] = []
    line_nos: list[int] = []
    for line_no, row in table.rows:
        t = parse_number(row[i_time], col_time, line_no, where)
        if t < 0.0:
            raise TwinInputError(f"{where}: column '{col_time}' has a negative time {t:g} at line {line_no}")
        if time_s and t <= time_s[-1]:
            raise TwinInputError(f"{where}: time not strictly increasing at line {line_no} "
                                 f"({col_time} = {t:g} after {time_s[-1]:g})")
        v = parse_number(row[i_speed], col_speed, line_no, where)
        if v < 0.0:
            raise TwinInputError(f"{where}: column '{col_speed}' has a negative speed {v:g} at line {line_no}")
        if i_grade is not None and col_grade is not None:
            grade_raw.append(parse_number(row[i_grade], col_grade, line_no, where))
        time_s.append(t)
        speed_raw.append(v)
        line_nos.append(line_no)
        phase.append(row[i_phase].strip() if i_phase >= 0 else "")

    if not time_s:
        raise TwinInputError(f"{where}: header found but no data rows")
    if len(time_s) < 2:
        raise TwinInputError(f"{where}: only {len(time_s)} data row; a cycle needs at least 2 samples")

    speed_mps = np.asarray(speed_raw, dtype=np.float64) / _SPEED_COLUMNS[col_speed]
    grade: np.ndarray | None = None
    if col_grade is not None:
        g_arr = np.asarray(grade_raw, dtype=np.float64)
        if col_grade == "grade_pct":
            g_arr = g_arr / 100.0
        elif col_grade == "grade_rad":
            steep_rad = np.flatnonzero(np.abs(g_arr) > math.pi / 4.0 + _GRADE_TOLERANCE)
            if steep_rad.size:
                k = int(steep_rad[0])
                raise TwinInputError(
                    f"{where}: column 'grade_rad' value {g_arr[k]:g} rad at line {line_nos[k]} is steeper "
                    f"than the grade limit of 45 degrees (100 %)"
                )
            g_arr = np.tan(g_arr)
        steep = np.flatnonzero(np.abs(g_arr) > _MAX_ABS_GRADE + _GRADE_TOLERANCE)
        if steep.size:
            k = int(steep[0])
            raise TwinInputError(
                f"{where}: column '{col_grade}' value {grade_raw[k]:g} at line {line_nos[k]} exceeds "
                f"the grade limit |grade| <= 1 (100 %)"
            )
        grade = g_arr
    return Cycle(name=name, time_s=np.asarray(time_s), speed_mps=speed_mps, grade=grade,
                 phase=tuple(phase), source=source)


def _read_csv_file(path: Path) -> Cycle:
    """Read a user cycle CSV from disk (see the module docstring for the format)."""
    where = f"cycle file '{path}'"
    if not path.exists():
        raise TwinInputError(f"{where}: file not found")
    if not path.is_file():
        raise TwinInputError(f"{where}: cannot read: not a regular file")
    try:
        size = path.stat().st_size
        if size > MAX_CYCLE_FILE_BYTES:
            raise TwinInputError(f"{where}: {size / 1e6:.0f} MB, more than the limit of "
                                 f"{MAX_CYCLE_FILE_BYTES / 1e6:.0f} MB")
        with path.open("r", encoding="utf-8-sig", newline="") as fh:
            return _parse_cycle_rows(fh, where, name=path.stem, source=str(path))
    except OSError as exc:
        raise TwinInputError(f"{where}: cannot read: {exc.strerror or exc}") from None


