"""Prescribed gears: a gear table that travels with its cycle (`Cycle.gears`) as data; the NEDC's is R83's.

The gear strategy that drives such a table is `twin.gears.Prescribed`.

NEDC encoding
-------------
Source: R83 Annex 4a, Tables 1 (elementary urban cycle, ECE-15) and 2 (extra-urban
cycle, EUDC), in the gear columns that JRC CO2MPAS uses
(``co2mpas/core/model/physical/cycle/NEDC.py``). The tables are transcribed in
``shared/reference/standards.md`` section 2. They are stored as data in
``twin/data/cycles/nedc_gears.csv``: :data:`ECE_SEGMENTS` is one 195-s ECE with times relative to its start. It is
repeated at :data:`ECE_STARTS_S` = 0, 195, 390, 585 s. :data:`EUDC_SEGMENTS` has times
relative to 780 s. Every segment is ``(t_start_s, t_end_s, state)``, half-open
``[t_start_s, t_end_s)``; the last one also holds t = 1180 s. ``state`` is R83's label:

* ``"PM"`` neutral, clutch engaged -> gear 0;
* ``"Kn"`` gear n engaged, clutch disengaged -> gear 0. This covers the last second
  of an idle before a launch and the clutch-out decelerations to a stop;
* ``"n"`` gear n engaged -> gear n;
* ``"a-b"`` R83's "–", the 2-s gear change from a to b. As in CO2MPAS, the switch
  sits in the middle of the window: gear a for the first half and gear b for the
  second. :func:`nedc_shift_windows` flags the whole window, so a model can
  cut the torque there.

The EUDC rows 9-12b (1066-1150 s) use the top gear, which is 5th for this gearbox
(standards.md note 2). The 4->5 shifts at 841 s and 981 s and the 5->4 shift at 895 s
have no 2-s window in the table, so they are instant.

Time per gear that this encoding gives over the whole NEDC (0-1180 s). A 2-s change
gives 1 s to each of its two gears:
gear 0 = 326 s, 1st = 110 s, 2nd = 239 s, 3rd = 182 s, 4th = 100 s, 5th = 223 s.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import ArrayLike

from twin.errors import TwinInputError


# ---------------------------------------------------------------------------------------------
# Prescribed gears: a gear table that travels with its cycle (the NEDC's is R83 Annex 4a)

Segment = tuple[float, float, str]

_STATE_RE = re.compile(r"^(?:PM|K(?P<k>[1-9])|(?P<g>[1-9])|(?P<a>[1-9])-(?P<b>[1-9]))$")


def _state_gears(state: str) -> tuple[int, int, bool]:
    """Map an R83 state label to (gear in first half, gear in second half, is gear change)."""
    m = _STATE_RE.match(state)
    if m is None:
        raise TwinInputError(f"bad gear state label {state!r} (valid: PM, Kn, n, a-b)")
    if m["g"] is not None:
        g = int(m["g"])
        return g, g, False
    if m["a"] is not None:
        return int(m["a"]), int(m["b"]), True
    return 0, 0, False  # PM or Kn: nothing transmits torque


@dataclass(frozen=True, eq=False)
class PrescribedGears:
    """Gears prescribed by time for one cycle: data that travels with the cycle (`Cycle.gears`).

    A lookup table: from `starts_s[k]` on, gear `gears[k]` (0 = neutral or clutch out), with
    `shift[k]` set inside a prescribed gear-change window; valid on [starts_s[0], end_s].
    """

    name: str
    starts_s: np.ndarray
    gears: np.ndarray
    shift: np.ndarray
    end_s: float
    source: str = ""

    @classmethod
    def from_segments(cls, name: str, segments: tuple[Segment, ...], source: str = "") -> PrescribedGears:
        """A table from contiguous (t_start_s, t_end_s, state) segments with R83's state labels; a 2-s
        change "a-b" gives gear a for its first half and gear b for its second (as JRC CO2MPAS does)."""
        starts: list[float] = []
        gears: list[int] = []
        shift: list[bool] = []
        t_expected = segments[0][0] if segments else 0.0
        for t_start, t_end, state in segments:
            if t_start != t_expected or t_end <= t_start:
                raise TwinInputError(f"gear table {name!r}: segments do not tile the cycle at {t_start:g} s")
            t_expected = t_end
            g_first, g_second, is_shift = _state_gears(state)
            starts.append(t_start)
            gears.append(g_first)
            shift.append(is_shift)
            if is_shift:
                starts.append(0.5 * (t_start + t_end))
                gears.append(g_second)
                shift.append(True)
        return cls(name, np.asarray(starts), np.asarray(gears, dtype=np.int64), np.asarray(shift, dtype=bool),
                   float(t_expected), source)

    def _rows(self, time_s: ArrayLike) -> np.ndarray:
        t = np.asarray(time_s, dtype=float)
        bad = ~((t >= self.starts_s[0]) & (t <= self.end_s))  # NaN fails both comparisons
        if np.any(bad):
            raise TwinInputError(f"time_s: the {self.name} gear table is defined for {self.starts_s[0]:g}.."
                                 f"{self.end_s:g} s, got {float(t[bad].flat[0])!r}")
        return np.searchsorted(self.starts_s, t, side="right") - 1

    def at(self, time_s: ArrayLike) -> np.ndarray:
        """The prescribed gear at each time (any shape; 0 = nothing transmits torque)."""
        return self.gears[self._rows(time_s)]

    def shift_windows(self, time_s: ArrayLike) -> np.ndarray:
        """True inside the prescribed gear-change windows (half-open, e.g. [54, 56) s)."""
        return self.shift[self._rows(time_s)]

    @property
    def max_gear(self) -> int:
        return int(self.gears.max(initial=0))


def _read_nedc_segments() -> tuple[tuple[Segment, ...], tuple[Segment, ...]]:
    """R83 Annex 4a Tables 1 (ECE-15) and 2 (EUDC) from `twin/data/cycles/nedc_gears.csv`."""
    import csv
    from importlib import resources

    parts: dict[str, list[Segment]] = {"ECE": [], "EUDC": []}
    with (resources.files("twin") / "data" / "cycles" / "nedc_gears.csv").open("r", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            parts[row["part"]].append((float(row["t_start_s"]), float(row["t_end_s"]), row["state"]))
    return tuple(parts["ECE"]), tuple(parts["EUDC"])


ECE_SEGMENTS, EUDC_SEGMENTS = _read_nedc_segments()
"""One elementary urban cycle (ECE-15, R83 Table 1; times from its start) and the extra-urban cycle
(EUDC, R83 Table 2, top gear = 5th; times from 780 s), as (t_start_s, t_end_s, state)."""

ECE_STARTS_S: Final[tuple[float, ...]] = (0.0, 195.0, 390.0, 585.0)
"""NEDC times (s) at which the four ECE-15 sub-cycles start (R83 Annex 4a)."""

EUDC_START_S: Final[float] = 780.0
"""NEDC time (s) at which the extra-urban cycle starts."""

NEDC_GEARS: Final[PrescribedGears] = PrescribedGears.from_segments(
    "nedc", tuple((t0 + a, t0 + b, s) for t0 in ECE_STARTS_S for a, b, s in ECE_SEGMENTS)
    + tuple((EUDC_START_S + a, EUDC_START_S + b, s) for a, b, s in EUDC_SEGMENTS),
    source="UN ECE R83 Annex 4a Tables 1-2 (twin/data/cycles/nedc_gears.csv)")
"""The gears R83 prescribes for a manual gearbox on the NEDC; `load_cycle('nedc')` attaches them."""

NEDC_DURATION_S: Final[float] = NEDC_GEARS.end_s
"""Length of the NEDC (s)."""
if NEDC_DURATION_S != 1180.0:
    raise RuntimeError(f"NEDC gear table ends at {NEDC_DURATION_S} s, not 1180 s")


def nedc_gear_schedule(time_s: ArrayLike) -> np.ndarray:
    """Prescribed NEDC gear (R83 Annex 4a) at each time, 0..1180 s (`NEDC_GEARS.at`)."""
    return NEDC_GEARS.at(time_s)


def nedc_shift_windows(time_s: ArrayLike) -> np.ndarray:
    """True inside the 2-s gear-change windows of the NEDC (`NEDC_GEARS.shift_windows`)."""
    return NEDC_GEARS.shift_windows(time_s)
