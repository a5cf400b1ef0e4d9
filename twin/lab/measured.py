"""Measured runs: what a DAQ and the dyno logged while the van drove, read and checked.

File format
-----------
A CSV file with one header row whose names carry their units (case-insensitive; lines starting with
``#`` and blank lines are skipped), one row per sample, at any rate from 1 to 100 Hz (the time stamps
need not be uniform):

* required: ``time_s`` (strictly increasing) and one driven-speed column ``speed_kmh`` | ``speed_kph`` |
  ``speed_mps`` (the speed the van actually did on the rollers);
* optional: ``battery_voltage_v``, ``battery_current_a`` (discharge positive), ``battery_power_w`` |
  ``battery_power_kw`` (at the pack terminals, discharge positive), ``wheel_force_n``, ``wheel_power_w`` |
  ``wheel_power_kw`` (from the dyno, traction positive), ``motor_speed_rpm`` | ``motor_speed_rad_s``,
  ``motor_torque_nm``, ``gear`` (0 = neutral), ``soc`` (fraction) | ``soc_pct``, ``grade_pct`` | ``grade``
  (fraction), ``phase`` (text label);
* any other column is ignored (and listed as such); a known quantity with a unit we do not know
  (``speed_mph``, ``battery_current_ma``) or without a unit (``speed``) is an error.

Beside the CSV an optional YAML sidecar with the same stem (``run.csv`` -> ``run.yaml``) says what the
CSV cannot (every key optional; an unknown key is an error): ``cycle`` (a builtin cycle name: its phase
labels, and its prescribed gears when the CSV has no gear column, are taken by time), ``final_ratio``,
``params`` (parameter file, relative to the sidecar), ``overrides`` (dotted ``key=value`` list or a
mapping), ``test_mass_kg``, ``ambient_c``, ``sample_rate_hz`` and ``duration_s`` (checked against the
CSV), ``channels`` (DAQ column name -> our column name, applied before anything else), ``signs``
(``battery_current``/``battery_power``: ``discharge_positive`` | ``charge_positive``; ``wheel``:
``traction_positive`` | ``braking_positive``), ``description``.

Validation
----------
Every problem raises :class:`~twin.errors.TwinInputError` with one line naming the file and, where it
applies, the column and line: missing time or speed, text in a numeric cell, an infinite value,
duplicate or decreasing time, a rate outside 1-100 Hz, a gap in the time stamps longer than
``MAX_DROPOUT_S``, a run shorter than ``MIN_DURATION_S``, any NaN in time or speed, a NaN stretch
longer than ``MAX_DROPOUT_S`` (or more than ``MAX_DROPOUT_FRACTION`` of a channel) in an optional
channel, a battery current whose sign contradicts the power, a sidecar that contradicts the CSV.

Dropouts (empty or ``nan`` cells in an optional channel, each stretch at most ``MAX_DROPOUT_S`` long)
are kept as NaN, never interpolated: they are reported per channel (samples and seconds) and left out
of every comparison and energy sum of that channel, on the model side too.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from twin.cycles.unit_csv import parse_number, read_unit_table
from twin.errors import TwinInputError
from twin.gears import PrescribedGears
from twin.limits import MAX_CSV_EXTRA_LINES, MAX_CYCLE_ROWS, MAX_MEASURED_FILE_BYTES
from twin.units import KPH_TO_MPS, KW_TO_W, RPM_TO_RAD_S

MIN_DURATION_S = 10.0
"""Shortest measured run accepted, s."""
MIN_RATE_HZ, MAX_RATE_HZ = 1.0, 100.0
"""Sample rates accepted (from the median time step)."""
MAX_DROPOUT_S = 1.0
"""Longest NaN stretch in an optional channel (and longest gap between time stamps beyond one step), s."""
MAX_DROPOUT_FRACTION = 0.05
"""Largest share of an optional channel's samples that may be dropouts."""
STANDSTILL_NOISE_KPH = 0.5
"""Negative speeds down to -0.5 km/h are sensor noise at rest and read as 0; below that, an error."""
WHEEL_FORCE_MIN_SPEED_MPS = 1.0
"""Wheel force from wheel power is read above this speed only (force from power is undefined at rest)."""
POWER_AGREEMENT = 0.10
"""battery_power_w and V x I, both given, must agree to 10 % (RMS difference / RMS power)."""
RATE_AGREEMENT = 0.02
"""A sidecar's sample_rate_hz or duration_s must match the CSV to 2 %."""

# quantity -> {unit suffix: (canonical name, factor to SI)}; '' = the column carries no unit by nature
_QUANTITIES: dict[str, dict[str, tuple[str, float]]] = {
    "speed": {"kmh": ("speed_mps", KPH_TO_MPS), "kph": ("speed_mps", KPH_TO_MPS), "mps": ("speed_mps", 1.0)},
    "battery_voltage": {"v": ("battery_voltage_v", 1.0)},
    "battery_current": {"a": ("battery_current_a", 1.0)},
    "battery_power": {"w": ("battery_power_w", 1.0), "kw": ("battery_power_w", KW_TO_W)},
    "wheel_force": {"n": ("wheel_force_n", 1.0)},
    "wheel_power": {"w": ("wheel_power_w", 1.0), "kw": ("wheel_power_w", KW_TO_W)},
    "motor_speed": {"rpm": ("motor_speed_rad_s", RPM_TO_RAD_S), "rad_s": ("motor_speed_rad_s", 1.0)},
    "motor_torque": {"nm": ("motor_torque_nm", 1.0)},
    "gear": {"": ("gear", 1.0)},
    "soc": {"": ("soc", 1.0), "pct": ("soc", 0.01)},
    "grade": {"pct": ("grade", 0.01), "": ("grade", 1.0)},
    "time": {"s": ("time_s", 1.0)},
}
CHANNELS: tuple[str, ...] = ("battery_voltage_v", "battery_current_a", "battery_power_w", "wheel_force_n",
                             "wheel_power_w", "motor_speed_rad_s", "motor_torque_nm", "gear", "soc", "grade")
"""Optional channels, by their canonical (SI) names."""
_OUR_NAMES = {f"{q}_{u}" if u else q for q, units in _QUANTITIES.items() for u in units} | {"phase"}

SIDECAR_KEYS = ("cycle", "final_ratio", "params", "overrides", "test_mass_kg", "ambient_c", "sample_rate_hz",
                "duration_s", "channels", "signs", "description")
_SIGNS = {"battery_current": ("discharge_positive", "charge_positive"),
          "battery_power": ("discharge_positive", "charge_positive"),
          "wheel": ("traction_positive", "braking_positive")}


@dataclass(frozen=True, eq=False)
class MeasuredRun:
    """One measured run in SI units, validated.

    Attributes:
        name: the CSV file's stem.
        source: the CSV path.
        time_s: sample times, s (strictly increasing).
        speed_mps: driven speed, m/s (no NaN).
        channels: optional channels present, by canonical name (NaN where a dropout is).
        phase: one label per sample ('' where none).
        dropouts: per channel with NaNs: samples, seconds (samples x median step), stretches.
        sidecar: the sidecar's contents ({} without one); sidecar_path: its path or None.
        ignored: CSV columns that are not ours.
    """

    name: str
    source: str
    time_s: np.ndarray
    speed_mps: np.ndarray
    channels: dict[str, np.ndarray]
    phase: tuple[str, ...]
    dropouts: dict[str, dict[str, float]] = field(default_factory=dict)
    sidecar: dict[str, Any] = field(default_factory=dict)
    sidecar_path: str | None = None
    ignored: tuple[str, ...] = ()

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])

    @property
    def step_s(self) -> float:
        """Median time step, s."""
        return float(np.median(np.diff(self.time_s)))

    def has(self, name: str) -> bool:
        return name in self.channels

    def battery_power_w(self) -> np.ndarray | None:
        """Terminal power: the logged power, else voltage x current, else None."""
        if "battery_power_w" in self.channels:
            return self.channels["battery_power_w"]
        if "battery_voltage_v" in self.channels and "battery_current_a" in self.channels:
            return self.channels["battery_voltage_v"] * self.channels["battery_current_a"]
        return None

    def wheel_power_w(self) -> np.ndarray | None:
        """Wheel power: logged, else wheel force x speed, else None."""
        if "wheel_power_w" in self.channels:
            return self.channels["wheel_power_w"]
        if "wheel_force_n" in self.channels:
            return self.channels["wheel_force_n"] * self.speed_mps
        return None

    def wheel_force_n(self, min_speed_mps: float = WHEEL_FORCE_MIN_SPEED_MPS) -> np.ndarray | None:
        """Wheel force: logged, else wheel power / speed (NaN below `min_speed_mps`), else None."""
        if "wheel_force_n" in self.channels:
            return self.channels["wheel_force_n"]
        if "wheel_power_w" in self.channels:
            v = self.speed_mps
            return np.where(v >= min_speed_mps, self.channels["wheel_power_w"] / np.maximum(v, min_speed_mps), np.nan)
        return None

    def overrides(self) -> list[str]:
        """The sidecar's parameter overrides as dotted `key=value` texts (test mass and final ratio included)."""
        out = list(_overrides_list(self.sidecar.get("overrides"), self.sidecar_path or self.source))
        if self.sidecar.get("test_mass_kg") is not None:
            out.append(f"vehicle.mass_kg={float(self.sidecar['test_mass_kg'])!r}")
        if self.sidecar.get("final_ratio") is not None:
            out.append(f"driveline.final_drive_ratio={float(self.sidecar['final_ratio'])!r}")
        return out

    def params_path(self) -> Path | None:
        """The sidecar's parameter file, resolved against the sidecar's folder."""
        p = self.sidecar.get("params")
        if not p:
            return None
        path = Path(p)
        if not path.is_absolute() and self.sidecar_path:
            path = Path(self.sidecar_path).parent / path
        return path

    def gear_table(self, max_shift_s: float = 2.0) -> PrescribedGears | None:
        """The logged gears as a prescribed-gear table (held from each sample to the next), or None.

        A neutral stretch of at most `max_shift_s` between two different gears is a gear change: it is
        written as the change at its middle, flagged as a shift window, which is how the R83 tables put
        a change (and what the models' prescribed-gear logic expects: each model then makes its own
        shift, with its own shift time, around that instant).
        """
        g = self.channels.get("gear")
        if g is None:
            return None
        ok = np.isfinite(g)
        t, gi = self.time_s[ok], g[ok].astype(np.int64)
        change = np.flatnonzero(np.concatenate([[True], gi[1:] != gi[:-1]]))
        starts, gears, shift = [], [], []
        k = 0
        while k < change.size:
            i = change[k]
            j = change[k + 1] if k + 1 < change.size else t.size  # first sample after this stretch
            prev_g = gears[-1] if gears else None
            nxt = gi[j] if j < t.size else None
            if (gi[i] == 0 and prev_g not in (None, 0) and nxt not in (None, 0) and nxt != prev_g
                    and t[j] - t[i] <= max_shift_s):
                shift_start = float(t[i])
                mid = 0.5 * (float(t[i]) + float(t[j]))
                starts += [shift_start, mid, float(t[j])]
                gears += [int(prev_g), int(nxt), int(nxt)]
                shift += [True, True, False]
                k += 2  # the next stretch (gear nxt) is already written
                continue
            starts.append(float(t[i]))
            gears.append(int(gi[i]))
            shift.append(False)
            k += 1
        return PrescribedGears(name="measured", starts_s=np.asarray(starts), gears=np.asarray(gears, dtype=np.int64),
                               shift=np.asarray(shift, dtype=bool), end_s=float(self.time_s[-1]), source=self.source)


# ------------------------------------------------------------------------------------------- sidecar


def _overrides_list(value: Any, where: str) -> list[str]:
    if value is None:
        return []
    if isinstance(value, dict):
        return [f"{k}={v}" for k, v in value.items()]
    if isinstance(value, list) and all(isinstance(x, str) and "=" in x for x in value):
        return list(value)
    raise TwinInputError(f"sidecar '{where}': overrides must be a list of 'key=value' or a mapping")


def read_sidecar(path: Path) -> dict[str, Any]:
    """The sidecar's mapping, its keys and value types checked (an unknown key is an error).

    Read with the parameter files' hardened reader (`twin.config.read_yaml`): bounded size, no anchors or
    aliases, text keys, no duplicate keys, bounded integers."""
    from twin.config import read_yaml

    where = f"sidecar '{path}'"
    data = read_yaml(path, "sidecar")
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise TwinInputError(f"{where}: must be a mapping of keys ({', '.join(SIDECAR_KEYS)})")
    unknown = sorted(str(k) for k in data if k not in SIDECAR_KEYS)
    if unknown:
        raise TwinInputError(f"{where}: unknown key(s) {', '.join(unknown)}; valid: {', '.join(SIDECAR_KEYS)}")
    for key in ("final_ratio", "test_mass_kg", "ambient_c", "sample_rate_hz", "duration_s"):
        v = data.get(key)
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)):
            raise TwinInputError(f"{where}: {key} must be a number, got {v!r}")
        if v is not None and key != "ambient_c" and v <= 0:
            raise TwinInputError(f"{where}: {key} must be > 0, got {v!r}")
    _overrides_list(data.get("overrides"), str(path))
    ch = data.get("channels")
    if ch is not None:
        if not isinstance(ch, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in ch.items()):
            raise TwinInputError(f"{where}: channels must map DAQ column names to ours (text to text)")
        bad = sorted(v for v in ch.values() if v.lower() not in _OUR_NAMES)
        if bad:
            raise TwinInputError(f"{where}: channels maps to unknown column(s) {', '.join(bad)}")
    signs = data.get("signs")
    if signs is not None:
        if not isinstance(signs, dict):
            raise TwinInputError(f"{where}: signs must be a mapping")
        for k, v in signs.items():
            if k not in _SIGNS or v not in _SIGNS[k]:
                valid = "; ".join(f"{a}: {' | '.join(b)}" for a, b in _SIGNS.items())
                raise TwinInputError(f"{where}: bad sign convention {k}: {v!r} (valid: {valid})")
    for key in ("cycle", "params", "description"):
        if data.get(key) is not None and not isinstance(data[key], str):
            raise TwinInputError(f"{where}: {key} must be text")
    return data


# ------------------------------------------------------------------------------------------- CSV


def _column_role(name: str, where: str) -> tuple[str, float] | None:
    """(canonical name, factor) of a header name, None when the column is not ours; bad units raise."""
    if name == "phase":
        return ("phase", 1.0)
    if name == "t_s":
        return ("time_s", 1.0)
    for q in sorted(_QUANTITIES, key=len, reverse=True):
        if name == q or name.startswith(q + "_"):
            unit = name[len(q) + 1:]
            units = _QUANTITIES[q]
            if unit in units:
                return units[unit]
            accepted = ", ".join(f"{q}_{u}" if u else q for u in units)
            if not unit:
                raise TwinInputError(f"{where}: column '{name}' carries no unit; accepted: {accepted}")
            raise TwinInputError(f"{where}: column '{name}': unit '{unit}' not understood; accepted: {accepted}")
    return None


def _nan_stretches(x: np.ndarray) -> list[tuple[int, int]]:
    """(first index, length) of each run of NaNs."""
    bad = np.isnan(x).astype(np.int8)
    d = np.diff(np.concatenate([[0], bad, [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return [(int(a), int(b - a)) for a, b in zip(starts, ends)]


def _check_size(path: Path, where: str) -> None:
    """Refuse a file too large to be a measured run before it is parsed: its size in bytes, then its line
    count (read in blocks, nothing kept: a 10-million-row file is refused in a fraction of a second)."""
    try:
        size = path.stat().st_size
        if size > MAX_MEASURED_FILE_BYTES:
            raise TwinInputError(f"{where}: {size / 1e6:.0f} MB is larger than the {MAX_MEASURED_FILE_BYTES / 1e6:.0f} "
                                 "MB a measured run may have")
        max_lines = MAX_CYCLE_ROWS + MAX_CSV_EXTRA_LINES
        lines = 0
        with path.open("rb") as fh:
            while block := fh.read(1 << 20):
                lines += block.count(b"\n")
                if lines > max_lines:
                    raise TwinInputError(f"{where}: more than {max_lines} lines; a measured run has at most "
                                         f"{MAX_CYCLE_ROWS} samples")
    except OSError as exc:
        raise TwinInputError(f"{where}: cannot read: {exc.strerror or exc}") from None


def read_measured(path: str | os.PathLike[str], sidecar: str | os.PathLike[str] | None = None) -> MeasuredRun:
    """Read and validate a measured run (see the module docstring); the sidecar defaults to `<stem>.yaml`.

    Raises:
        TwinInputError: any problem with the file or its sidecar, in one line.
    """
    path = Path(path)
    where = f"measured run '{path}'"
    if not path.is_file():
        raise TwinInputError(f"{where}: file not found" if not path.exists() else f"{where}: not a regular file")
    side_path = Path(sidecar) if sidecar is not None else path.with_suffix(".yaml")
    if sidecar is not None and not side_path.is_file():
        raise TwinInputError(f"sidecar '{side_path}': file not found")
    meta = read_sidecar(side_path) if side_path.is_file() else {}
    rename = {k.strip().lower(): v.strip().lower() for k, v in (meta.get("channels") or {}).items()}
    _check_size(path, where)
    try:
        with path.open("r", encoding="utf-8-sig", newline="") as fh:
            table = read_unit_table(fh, where, rename=rename, rename_source="the sidecar")
    except OSError as exc:
        raise TwinInputError(f"{where}: cannot read: {exc.strerror or exc}") from None
    header = table.header
    roles: dict[str, tuple[int, str, float]] = {}
    ignored: list[str] = []
    for i, h in enumerate(header):
        role = _column_role(h, where)
        if role is None:
            ignored.append(h)
            continue
        canon, factor = role
        if canon in roles:
            raise TwinInputError(f"{where}: columns '{header[roles[canon][0]]}' and '{h}' give the same quantity; "
                                 f"keep one")
        roles[canon] = (i, h, factor)
    found = ", ".join(repr(h) for h in header)
    if "time_s" not in roles:
        raise TwinInputError(f"{where}: missing time column time_s; found {found}")
    if "speed_mps" not in roles:
        raise TwinInputError(f"{where}: missing driven-speed column (speed_kmh, speed_kph or speed_mps); "
                             f"found {found}")
    data = table.rows
    if len(data) < 2:
        raise TwinInputError(f"{where}: needs at least 2 data rows, got {len(data)}")
    numeric = {c: r for c, r in roles.items() if c != "phase"}
    values = {c: np.empty(len(data)) for c in numeric}
    phase: list[str] = []
    i_phase = roles["phase"][0] if "phase" in roles else -1
    for k, (line_no, row) in enumerate(data):
        for c, (i, h, _) in numeric.items():
            values[c][k] = parse_number(row[i], h, line_no, where, missing_ok=True)
        phase.append(row[i_phase].strip() if i_phase >= 0 else "")
    line_of = [n for n, _ in data]
    for c, (_, _, factor) in numeric.items():
        values[c] *= factor

    # time
    t = values.pop("time_s")
    if np.isnan(t).any():
        k = int(np.flatnonzero(np.isnan(t))[0])
        raise TwinInputError(f"{where}: time_s is empty at line {line_of[k]}")
    dt = np.diff(t)
    if (dt <= 0).any():
        k = int(np.flatnonzero(dt <= 0)[0]) + 1
        what = "duplicate time" if dt[k - 1] == 0 else "time goes backwards"
        raise TwinInputError(f"{where}: {what} at line {line_of[k]} ({t[k]:g} s after {t[k - 1]:g} s)")
    step = float(np.median(dt))
    rate = 1.0 / step
    if not (MIN_RATE_HZ * (1 - 1e-6) <= rate <= MAX_RATE_HZ * (1 + 1e-6)):
        raise TwinInputError(f"{where}: sample rate {rate:.3g} Hz outside {MIN_RATE_HZ:g}-{MAX_RATE_HZ:g} Hz")
    gaps = np.flatnonzero(dt > step + MAX_DROPOUT_S + 1e-9)
    if gaps.size:
        k = int(gaps[0]) + 1
        raise TwinInputError(f"{where}: the log has a gap of {dt[k - 1]:.3g} s at line {line_of[k]} "
                             f"({t[k - 1]:g} -> {t[k]:g} s; at most {MAX_DROPOUT_S:g} s may be missing)")
    duration = float(t[-1] - t[0])
    if duration < MIN_DURATION_S:
        raise TwinInputError(f"{where}: the run lasts {duration:g} s; at least {MIN_DURATION_S:g} s are needed")

    # speed
    v = values.pop("speed_mps")
    col_v = roles["speed_mps"][1]
    if np.isnan(v).any():
        k = int(np.flatnonzero(np.isnan(v))[0])
        raise TwinInputError(f"{where}: column '{col_v}' (the driven speed, required) is empty at line "
                             f"{line_of[k]}; the speed may have no dropouts")
    if (v < -STANDSTILL_NOISE_KPH * KPH_TO_MPS).any():
        k = int(np.flatnonzero(v < -STANDSTILL_NOISE_KPH * KPH_TO_MPS)[0])
        raise TwinInputError(f"{where}: column '{col_v}' has a negative speed at line {line_of[k]}")
    v = np.maximum(v, 0.0)

    # optional channels: dropouts, ranges
    dropouts: dict[str, dict[str, float]] = {}
    for c, x in values.items():
        col = roles[c][1]
        runs = _nan_stretches(x)
        if not runs:
            continue
        longest = max(runs, key=lambda r: r[1])
        if longest[1] == len(x):
            raise TwinInputError(f"{where}: column '{col}' has no values")
        if longest[1] * step > MAX_DROPOUT_S + 1e-9:
            k = longest[0]
            raise TwinInputError(f"{where}: column '{col}' has a NaN stretch of {longest[1] * step:.3g} s from line "
                                 f"{line_of[k]} (t = {t[k]:g} s); dropouts of at most {MAX_DROPOUT_S:g} s are "
                                 f"accepted")
        n_nan = int(np.isnan(x).sum())
        if n_nan > MAX_DROPOUT_FRACTION * len(x):
            raise TwinInputError(f"{where}: column '{col}' is missing in {100.0 * n_nan / len(x):.1f} % of the samples "
                                 f"(at most {100 * MAX_DROPOUT_FRACTION:g} % accepted)")
        dropouts[c] = {"samples": n_nan, "seconds": n_nan * step, "stretches": len(runs)}
    if "gear" in values:
        g = values["gear"]
        ok = np.isfinite(g)
        if (np.abs(g[ok] - np.round(g[ok])) > 1e-9).any() or (g[ok] < 0).any():
            k = int(np.flatnonzero(ok & ((np.abs(g - np.round(g)) > 1e-9) | (g < 0)))[0])
            raise TwinInputError(f"{where}: column 'gear' must hold whole numbers >= 0 (0 = neutral), got {g[k]:g} "
                                 f"at line {line_of[k]}")
    if "soc" in values:
        s = values["soc"]
        bad = np.flatnonzero(np.isfinite(s) & ((s < 0) | (s > 1)))
        if bad.size:
            raise TwinInputError(f"{where}: column '{roles['soc'][1]}' outside 0..1 (100 %) at line "
                                 f"{line_of[int(bad[0])]}")
    if "grade" in values:
        bad = np.flatnonzero(np.abs(np.nan_to_num(values["grade"])) > 1.0)
        if bad.size:
            raise TwinInputError(f"{where}: column '{roles['grade'][1]}' exceeds 100 % at line "
                                 f"{line_of[int(bad[0])]}")

    # sign conventions, then the checks that the signs agree
    signs = meta.get("signs") or {}
    for key, canon in (("battery_current", "battery_current_a"), ("battery_power", "battery_power_w")):
        if signs.get(key) == "charge_positive" and canon in values:
            values[canon] = -values[canon]
    if signs.get("wheel") == "braking_positive":
        for canon in ("wheel_force_n", "wheel_power_w"):
            if canon in values:
                values[canon] = -values[canon]
    _check_signs(values, v, where)

    # sidecar against the CSV
    side_where = f"sidecar '{side_path}'"
    if meta.get("sample_rate_hz") is not None and abs(meta["sample_rate_hz"] - rate) > RATE_AGREEMENT * rate:
        raise TwinInputError(f"{side_where}: sample_rate_hz {meta['sample_rate_hz']:g} contradicts the CSV "
                             f"({rate:.4g} Hz)")
    if meta.get("duration_s") is not None and abs(meta["duration_s"] - duration) > RATE_AGREEMENT * duration:
        raise TwinInputError(f"{side_where}: duration_s {meta['duration_s']:g} contradicts the CSV ({duration:g} s)")
    over = dict(o.split("=", 1) for o in _overrides_list(meta.get("overrides"), str(side_path)))
    for key, dotted in (("final_ratio", "driveline.final_drive_ratio"), ("test_mass_kg", "vehicle.mass_kg")):
        if meta.get(key) is not None and dotted in over:
            try:
                same = math.isclose(float(over[dotted]), float(meta[key]), rel_tol=1e-9)
            except ValueError:
                same = False
            if not same:
                raise TwinInputError(f"{side_where}: {key} {meta[key]:g} contradicts overrides {dotted}={over[dotted]}")
    labels = tuple(phase)
    if meta.get("cycle"):
        labels = _phases_from_cycle(meta["cycle"], t, labels, side_where)
    return MeasuredRun(name=path.stem, source=str(path), time_s=t, speed_mps=v, channels=values, phase=labels,
                       dropouts=dropouts, sidecar=meta, sidecar_path=str(side_path) if side_path.is_file() else None,
                       ignored=tuple(ignored))


def _check_signs(values: dict[str, np.ndarray], v: np.ndarray, where: str) -> None:
    """A battery current that is negative while the pack delivers power (or the power itself flipped)."""
    hint = ("discharge must be positive; if the DAQ logs charge as positive, set signs: {battery_current: "
            "charge_positive} in the sidecar")
    i = values.get("battery_current_a")
    u = values.get("battery_voltage_v")
    p = values.get("battery_power_w")
    if i is not None and p is not None:
        ok = np.isfinite(i) & np.isfinite(p)
        if np.sum(i[ok] * p[ok]) < 0:
            raise TwinInputError(f"{where}: battery_current_a has the opposite sign of battery_power_w ({hint})")
        if u is not None:
            ok &= np.isfinite(u)
            rms_p = math.sqrt(float(np.mean(p[ok] ** 2))) if ok.any() else 0.0
            rms_d = math.sqrt(float(np.mean((p[ok] - u[ok] * i[ok]) ** 2))) if ok.any() else 0.0
            if rms_p > 0 and rms_d > POWER_AGREEMENT * rms_p:
                raise TwinInputError(f"{where}: battery_power_w differs from battery_voltage_v x battery_current_a by "
                                     f"{100 * rms_d / rms_p:.0f} % RMS")
        return
    ref = p if p is not None else None
    if ref is None and "wheel_power_w" in values:
        ref = values["wheel_power_w"]
    if ref is None and "wheel_force_n" in values:
        ref = values["wheel_force_n"] * v
    if i is None or ref is None:
        return
    ok = np.isfinite(i) & np.isfinite(ref)
    big = ok & (np.abs(ref) > 0.2 * np.nanmax(np.abs(ref))) if ok.any() else ok
    if big.sum() >= 5 and float(np.mean(np.sign(i[big]) * np.sign(ref[big]))) < 0:
        raise TwinInputError(f"{where}: battery_current_a is negative where the wheels take power ({hint})")


def _phases_from_cycle(name: str, t: np.ndarray, labels: tuple[str, ...], where: str) -> tuple[str, ...]:
    """Phase labels of a builtin cycle at the measured times (a CSV phase column wins)."""
    from twin.cycles import BUILTIN_CYCLES, CYCLE_ALIASES, load_cycle

    key = CYCLE_ALIASES.get(name.strip().lower(), name.strip().lower())
    if key not in BUILTIN_CYCLES:
        raise TwinInputError(f"{where}: cycle {name!r} is not a builtin cycle ({', '.join(BUILTIN_CYCLES)})")
    cyc = load_cycle(key)
    if t[-1] > cyc.time_s[-1] + 1.0:
        raise TwinInputError(f"{where}: cycle {name!r} lasts {cyc.duration_s:g} s, the CSV runs to {t[-1]:g} s")
    if any(labels):
        return labels
    idx = np.clip(np.searchsorted(cyc.time_s, t - 1e-9, side="left"), 0, len(cyc) - 1)
    return tuple(cyc.phase[i] for i in idx)


def builtin_cycle_gears(run: MeasuredRun) -> PrescribedGears | None:
    """The prescribed gears of the sidecar's builtin cycle, if it has them."""
    name = run.sidecar.get("cycle")
    if not name:
        return None
    from twin.cycles import load_cycle

    return load_cycle(name).gears
