"""The replay behind `twin view`: a forward run's saved states and logged signals, looked up at a cycle time,
and the clock that moves that time (play, pause, play speed, seek). Pure numpy, no MuJoCo Studio, so the
tests check it without a browser.

A forward run logs one row per control step (`RunRecord.log`: the row k holds what happened during the
step that starts at ``time_s[k]``) and saves qpos at every step boundary (`RunRecord.traj_time_s`). The
replay shows, at cycle time t, the positions interpolated linearly between the saved states (as the videos
do, `twin.render.frames.interpolate_qpos`) and the logged signals of the step that contains t (no
interpolation: the figures shown are the run's own numbers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twin.errors import TwinInputError, param
from twin.render.frames import interpolate_qpos
from twin.render.overlay import BAND_KMH, tolerance_band_kmh
from twin.render.record import RunRecord
from twin.units import MPS_TO_KPH

PLAY_SPEEDS: tuple[float, ...] = (0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0)
"""Play speeds the panel offers (seconds of cycle per second of wall time)."""

NEEDED_LOG_KEYS: tuple[str, ...] = ("time_s", "speed_ref_mps", "speed_mps", "gear", "motor_speed_rad_s",
                                    "motor_torque_nm", "battery_soc", "battery_internal_power_w")
"""The logged signals the panels show; a trajectory without them cannot be replayed."""


@dataclass(frozen=True)
class Sample:
    """The run at one cycle time (the logged step that contains it).

    Attributes:
        time_s: the cycle time asked for [s] (clamped to the run).
        index: row of the log.
        speed_kmh: roller speed [km/h].
        speed_ref_kmh: the trace [km/h].
        band_lo_kmh: lower edge of the tolerance band [km/h].
        band_hi_kmh: upper edge [km/h].
        gear: engaged gear (0: neutral or shifting).
        motor_speed_rad_s: motor shaft speed [rad/s].
        motor_torque_nm: motor torque [N m].
        soc: state of charge [-].
        battery_power_w: battery internal power [W], positive discharging.
        phase: the cycle phase, '' when unknown.
    """

    time_s: float
    index: int
    speed_kmh: float
    speed_ref_kmh: float
    band_lo_kmh: float
    band_hi_kmh: float
    gear: int
    motor_speed_rad_s: float
    motor_torque_nm: float
    soc: float
    battery_power_w: float
    phase: str


class Replay:
    """A forward run ready to be shown: state and signals at any cycle time.

    Args:
        record: the run (`RunRecord.from_npz` or `RunRecord.from_result`).
        first_behind_s: the first second the van cannot follow the trace (summary
            ``trace.first_infeasible_s``), or None when it follows the whole trace.

    Raises:
        TwinInputError: the record lacks a logged signal the panels show, or has no step.
    """

    def __init__(self, record: RunRecord, first_behind_s: float | None = None) -> None:
        missing = [k for k in NEEDED_LOG_KEYS if k not in record.log]
        if missing:
            raise TwinInputError(f"the trajectory has no logged {', '.join(missing)} (not a forward run of this "
                                 f"twin, or written by an older version); save the run again with `twin run {param('out')}`")
        t = np.asarray(record.log["time_s"], dtype=float)
        if t.size < 1:
            raise TwinInputError("the trajectory has no logged step")
        self.record = record
        self.time_s = t
        log = record.log
        self.speed_kmh = np.asarray(log["speed_mps"], dtype=float) * MPS_TO_KPH
        self.speed_ref_kmh = np.asarray(log["speed_ref_mps"], dtype=float) * MPS_TO_KPH
        self.band_lo_kmh, self.band_hi_kmh = tolerance_band_kmh(t, self.speed_ref_kmh)
        self.band_kmh = BAND_KMH
        self.gear = np.asarray(log["gear"]).astype(int)
        self.motor_speed_rad_s = np.asarray(log["motor_speed_rad_s"], dtype=float)
        self.motor_torque_nm = np.asarray(log["motor_torque_nm"], dtype=float)
        self.soc = np.asarray(log["battery_soc"], dtype=float)
        self.battery_power_w = np.asarray(log["battery_internal_power_w"], dtype=float)
        phases = record.phase_labels()
        self.phase = tuple(phases) if phases is not None else None
        ok = first_behind_s is not None and math.isfinite(float(first_behind_s))
        self.first_behind_s = float(first_behind_s) if ok else None

    @property
    def start_s(self) -> float:
        """First cycle time of the run [s]."""
        return float(self.record.start_s)

    @property
    def end_s(self) -> float:
        """Last cycle time of the run [s]."""
        return float(self.record.end_s)

    def clamp(self, t_s: float) -> float:
        """t_s held inside the run."""
        return min(max(float(t_s), self.start_s), self.end_s)

    def index(self, t_s: float) -> int:
        """Row of the log whose step contains t_s (the last row at the end of the run)."""
        i = int(np.searchsorted(self.time_s, self.clamp(t_s), side="right")) - 1
        return min(max(i, 0), self.time_s.size - 1)

    def qpos(self, t_s: float) -> np.ndarray:
        """(nq,) positions at t_s, linear between the saved states."""
        rec = self.record
        return interpolate_qpos(rec.traj_time_s, rec.qpos, np.array([self.clamp(t_s)]))[0]

    def sample(self, t_s: float) -> Sample:
        """The logged signals at t_s."""
        t = self.clamp(t_s)
        i = self.index(t)
        return Sample(time_s=t, index=i, speed_kmh=float(self.speed_kmh[i]), speed_ref_kmh=float(self.speed_ref_kmh[i]),
                      band_lo_kmh=float(self.band_lo_kmh[i]), band_hi_kmh=float(self.band_hi_kmh[i]),
                      gear=int(self.gear[i]), motor_speed_rad_s=float(self.motor_speed_rad_s[i]),
                      motor_torque_nm=float(self.motor_torque_nm[i]), soc=float(self.soc[i]),
                      battery_power_w=float(self.battery_power_w[i]),
                      phase=self.phase[i] if self.phase is not None else "")


class ReplayClock:
    """Cycle time as the viewer shows it: moves with wall time × play speed while playing, stops at the end.

    The panel (viewer thread) and the loop that poses the scene (main thread) share one clock; the
    methods are small enough that Python's GIL makes each of them atomic for this use (one writer per
    control, the loop only reads), so there is no lock.

    Args:
        start_s: first cycle time [s].
        end_s: last cycle time [s].
        at_s: where to start (clamped).
        playing: start playing (True) or paused.
        speed: play speed, > 0.
    """

    def __init__(self, start_s: float, end_s: float, at_s: float | None = None, playing: bool = True,
                 speed: float = 1.0) -> None:
        if not end_s >= start_s:
            raise TwinInputError(f"replay: the run ends ({end_s} s) before it starts ({start_s} s)")
        self.start_s, self.end_s = float(start_s), float(end_s)
        self.time_s = self.start_s if at_s is None else self._clamp(at_s)
        self.playing = bool(playing)
        self.speed = self._check_speed(speed)

    def _clamp(self, t_s: float) -> float:
        return min(max(float(t_s), self.start_s), self.end_s)

    @staticmethod
    def _check_speed(speed: float) -> float:
        s = float(speed)
        if not (math.isfinite(s) and s > 0.0):
            raise TwinInputError(f"play speed must be a positive number, got {speed!r}")
        return s

    def advance(self, wall_dt_s: float) -> float:
        """Move on by wall_dt_s of wall time (nothing when paused); pause at the end. Returns the time."""
        if self.playing and wall_dt_s > 0.0:
            self.time_s = self._clamp(self.time_s + wall_dt_s * self.speed)
            if self.time_s >= self.end_s:
                self.playing = False
        return self.time_s

    def seek(self, t_s: float) -> float:
        """Jump to t_s (clamped). Returns the time."""
        self.time_s = self._clamp(t_s)
        return self.time_s

    def set_speed(self, speed: float) -> None:
        """Change the play speed (> 0)."""
        self.speed = self._check_speed(speed)

    def toggle(self) -> bool:
        """Play <-> pause (play from the start again when at the end). Returns whether it plays now."""
        if not self.playing and self.time_s >= self.end_s:
            self.time_s = self.start_s
        self.playing = not self.playing
        return self.playing
