from __future__ import annotations

import os
from dataclasses import dataclass, field
import numpy as np

from twin.errors import TwinInputError, first_line as _first_line


# ------------------------------------------------------------------------------------------------
# what a video needs from a run


@dataclass(frozen=True)
class RunRecord:
    """The parts of a forward run a video shows.

    Attributes:
        traj_time_s: (n+1,) times of the saved states [s].
        qpos: (n+1, nq) saved positions.
        log: per control step: time_s, speed_ref_mps, speed_mps, gear, motor_speed_rad_s,
            motor_torque_nm, battery_soc, battery_internal_power_w, and "phase" when known.
        cycle: the cycle's name (summary "cycle").
        final_ratio: the final-drive ratio (summary "final_ratio"), or None.
        scene: the scene recorded with the run (summary "scene"), or None.
        vehicle: the parameter set's name.
    """

    traj_time_s: np.ndarray
    qpos: np.ndarray
    log: dict[str, np.ndarray] = field(default_factory=dict)
    cycle: str = ""
    final_ratio: float | None = None
    scene: str | None = None
    vehicle: str = ""

    LOG_KEYS = ("time_s", "speed_ref_mps", "speed_mps", "gear", "motor_speed_rad_s", "motor_torque_nm",
                "battery_soc", "battery_internal_power_w")

    @property
    def start_s(self) -> float:
        """First saved time."""
        return float(self.traj_time_s[0])

    @property
    def end_s(self) -> float:
        """Last saved time (the end of the run)."""
        return float(self.traj_time_s[-1])

    @classmethod
    def from_result(cls, result, params=None) -> RunRecord:  # noqa: ANN001 - RunResult, VehicleParams
        """From a forward `RunResult` (with `record_trajectory`).

        Raises:
            TwinInputError: the result has no trajectory (backward model, or not recorded).
        """
        traj = (getattr(result, "extras", None) or {}).get("trajectory")
        if traj is None:
            model = (getattr(result, "summary", None) or {}).get("model", "?")
            raise TwinInputError(f"a video needs the forward model's trajectory; this run ({model} model) has none")
        series = result.series
        log = {k: np.asarray(series[k]) for k in cls.LOG_KEYS if k in series}
        if "phase" in series:
            log["phase"] = np.asarray(series["phase"]).astype(str)
        s = result.summary or {}
        p = params if params is not None else getattr(result, "params", None)
        return cls(traj_time_s=np.asarray(traj["time_s"], dtype=float), qpos=np.asarray(traj["qpos"]), log=log,
                   cycle=str(s.get("cycle", "")), final_ratio=s.get("final_ratio"), scene=s.get("forward", {}).get("scene", s.get("scene")),
                   vehicle=getattr(p, "name", "") if p is not None else "")

    @classmethod
    def from_npz(cls, path: str | os.PathLike[str], summary: dict | None = None, vehicle: str = "") -> RunRecord:
        """From a `trajectory.npz` written by `twin run --out` (keys traj_time_s, qpos, log_*).

        Raises:
            TwinInputError: the file is missing, unreadable or lacks traj_time_s / qpos.
        """
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except FileNotFoundError:
            raise TwinInputError(f"'{path}' does not exist") from None
        except Exception as exc:  # noqa: BLE001 - truncated or foreign file: zipfile, zlib, numpy format errors
            raise TwinInputError(f"'{path}' is not a readable trajectory file ({_first_line(exc)})") from None
        for key in ("traj_time_s", "qpos"):
            if key not in data:
                raise TwinInputError(f"'{path}' has no '{key}' array (not a twin trajectory)")
        t, q = data["traj_time_s"], data["qpos"]
        for key, arr in (("traj_time_s", t), ("qpos", q)):
            if arr.dtype.kind not in "fiu" or not np.all(np.isfinite(arr)):
                raise TwinInputError(f"'{path}': '{key}' must hold finite numbers, got {arr.dtype} data")
        if q.ndim != 2 or q.shape[0] != t.shape[0] or t.shape[0] < 1:
            raise TwinInputError(f"'{path}': qpos {q.shape} does not match traj_time_s {t.shape}")
        log = {k[4:]: v for k, v in data.items() if k.startswith("log_")}
        if "phase" in log:
            log["phase"] = log["phase"].astype(str)
        s = summary or {}
        return cls(traj_time_s=np.asarray(t, dtype=float), qpos=q, log=log, cycle=str(s.get("cycle", "")),
                   final_ratio=s.get("final_ratio"), scene=s.get("forward", {}).get("scene", s.get("scene")), vehicle=vehicle)

    def phase_labels(self) -> tuple[str, ...] | None:
        """Cycle phase of every logged step: the log's own, else from the built-in cycle of that name."""
        t = self.log.get("time_s")
        if t is None or len(t) == 0:
            return None
        if "phase" in self.log:
            return tuple(str(x) for x in self.log["phase"])
        try:
            from twin.cycles import BUILTIN_CYCLES, CYCLE_ALIASES, load_cycle

            name = self.cycle.lower()
            if name not in BUILTIN_CYCLES and name not in CYCLE_ALIASES:
                return None
            cyc = load_cycle(name)
        except Exception:  # noqa: BLE001 - no phases is not an error
            return None
        labels = cyc.phase
        if not any(labels):
            return None
        idx = np.clip(np.searchsorted(cyc.time_s, np.asarray(t, dtype=float), side="right") - 1, 0, len(labels) - 1)
        return tuple(labels[i] for i in idx)
