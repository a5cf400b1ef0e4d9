"""Convert the measured induction motor/inverter maps in this folder (``MC_AC*.m``) into the twin's map format.

Usage::

    python models/van/maps/convert.py [--params YAML] [--out-dir DIR] [--force] [--check] [NAME ...]

NAME is a source file's id (``MC_AC25``, ``MC_AC30``, ``MC_AC83``; default: all three). Each ``MC_AC*.m``
is a public data file of NREL's vehicle simulator (``README.md`` here: provenance, licence). It holds a
speed axis (rad/s), a torque axis (N m), a table of drive efficiency (motor + inverter) on that grid
and the maximum-torque curve. The script reads those four with its own small reader (no MATLAB), then:

1. **Losses where the table is defined** (speed > 0 and torque > 0): ``L = (1/eta - 1) * T * w``.
2. **The rest of the grid, as the source file itself does it** (its "CONVERT EFFICIENCY MAP TO INPUT
   POWER MAP" block): losses symmetric in torque (generating mirrors motoring), the zero-torque column
   takes the loss of the smallest positive torque, the zero-speed row the loss of the smallest positive
   speed. The source's entries at torque <= 0 or speed 0 are not used (neither does the source). The
   torque axis is the positive one mirrored: MC_AC83 lists -190.0 N m where +189.8 N m is meant.
3. **Scaling to the van, one rule for every map**: torque by ``k_T = T_peak,van / T_peak,src`` and speed
   by ``k_w = w_base,van / w_base,src`` with ``w_base = P_peak / T_peak`` (``P_peak,src`` the largest
   ``T_max(w) * w`` of the source's maximum-torque curve). The source's peak torque then lands on the
   van's 137.5 N m and its peak power on the van's 25.92 kW, so the van's envelope lies on the measured
   part of the table. The efficiency is kept at the scaled point: ``eta_van(k_w w, k_T T) = eta_src(w, T)``,
   i.e. every loss is multiplied by ``k_T * k_w``.
4. **Written** with :meth:`twin.physics.motor.MotorMap.to_csv` as ``mc_ac25.csv`` etc. (long format
   ``speed_rad_s,torque_nm,loss_w``, rows by speed then torque), with a comment block saying all of this.

The van's peak torque and power come from ``--params`` (default ``models/van/params.yaml``). A file that
exists is kept unless ``--force``. ``--check`` writes nothing: it rebuilds each map and compares it with the
CSV in ``--out-dir`` (exit 1 on a difference). Bad input (a source value that is not a number, NaN, an
efficiency outside (0, 1], an axis that does not increase, a table of the wrong size): one line naming the
file and the cell, exit 2, nothing written.
"""

from __future__ import annotations

import argparse
import hashlib
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SOURCES = ("MC_AC25", "MC_AC30", "MC_AC83")
RULE = ("torque x k_T = T_peak,van / T_peak,src; speed x k_w = w_base,van / w_base,src with "
        "w_base = P_peak / T_peak; efficiency kept at the scaled point (loss x k_T k_w)")


class SourceError(ValueError):
    """A source file this script cannot convert (the message names the file and the cell)."""


@dataclass(frozen=True)
class Source:
    """What the converter takes from one ``MC_AC*.m`` file (the source's own units: rad/s, N m, fraction)."""

    path: Path
    name: str
    description: str
    speed_rad_s: np.ndarray  # rows of the table
    torque_nm: np.ndarray  # columns of the table
    efficiency: np.ndarray  # (speed, torque)
    max_torque_nm: np.ndarray  # per speed of speed_rad_s

    @property
    def peak_torque_nm(self) -> float:
        return float(self.max_torque_nm.max())

    @property
    def peak_power_w(self) -> float:
        return float((self.max_torque_nm * self.speed_rad_s).max())


# ---------------------------------------------------------------------------------------------------- reading


def _strip_comments(text: str) -> str:
    """The text without MATLAB comments (``%`` to the end of the line) and with ``...`` continuations joined.
    The four assignments this reader needs hold no strings, so a ``%`` always starts a comment there."""
    lines = []
    for raw in text.replace("\r\n", "\n").replace("\r", "\n").split("\n"):
        line = raw.split("%", 1)[0]
        if "..." in line:
            line = line.split("...", 1)[0] + " "
            lines.append(line)
        else:
            lines.append(line + "\n")
    return "".join(lines)


def _assignment(code: str, name: str, path: Path) -> str:
    """The right-hand side of ``name = ...;`` (the last one in the file), brackets included."""
    hits = list(re.finditer(rf"(?m)^\s*{name}\s*=", code))
    if not hits:
        raise SourceError(f"{path}: no assignment to {name}")
    start = hits[-1].end()
    depth, k = 0, start
    while k < len(code):
        ch = code[k]
        if ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        elif ch == ";" and depth == 0:
            return code[start:k].strip()
        k += 1
    raise SourceError(f"{path}: the assignment to {name} does not end with ';'")


def _matrix(body: str, name: str, path: Path) -> np.ndarray:
    """A bracketed numeric literal: rows by newline or ';', entries by blanks or ','."""
    rows = []
    for r, row_text in enumerate(re.split(r"[;\n]", body), start=1):
        cells = [c for c in re.split(r"[\s,]+", row_text.strip()) if c]
        if not cells:
            continue
        row = []
        for c, cell in enumerate(cells, start=1):
            try:
                value = float(cell)
            except ValueError:
                raise SourceError(f"{path}: {name} row {r}, column {c}: {cell!r} is not a number") from None
            if not math.isfinite(value):
                raise SourceError(f"{path}: {name} row {r}, column {c}: {cell!r} is not finite (NaN or inf)")
            row.append(value)
        rows.append(row)
    if not rows:
        raise SourceError(f"{path}: {name} is empty")
    width = len(rows[0])
    for r, row in enumerate(rows, start=1):
        if len(row) != width:
            raise SourceError(f"{path}: {name} row {r} has {len(row)} entries, row 1 has {width}")
    return np.array(rows, dtype=float)


_FACTOR = r"([0-9.eE+-]+)"


def _value(code: str, name: str, path: Path, env: dict[str, np.ndarray]) -> np.ndarray:
    """Evaluate the few expression forms the data files use: ``[..]``, ``F*[..]``, ``[..]*(2*pi)/60``,
    ``-1*[..]`` and ``a.*b`` of two names read before."""
    rhs = _assignment(code, name, path)
    m = re.fullmatch(r"(\w+)\s*\.\*\s*(\w+)", rhs)
    if m:
        a, b = m.groups()
        for n in (a, b):
            if n not in env:
                env[n] = _value(code, n, path, env)
        if env[a].shape != env[b].shape:
            raise SourceError(f"{path}: {name} = {a}.*{b} with shapes {env[a].shape} and {env[b].shape}")
        return env[a] * env[b]
    m = re.fullmatch(rf"(?:{_FACTOR}\s*\*\s*)?\[(.*)\]\s*(\*\s*\(\s*2\s*\*\s*pi\s*\)\s*/\s*60)?", rhs, flags=re.S)
    if not m:
        raise SourceError(f"{path}: {name} = {rhs[:40]!r}...: not a form this reader knows")
    factor, body, rpm = m.groups()
    out = _matrix(body, name, path)
    if factor is not None:
        out = out * float(factor)
    if rpm:
        out = out * (2.0 * math.pi) / 60.0
    return out


def _vector(arr: np.ndarray, name: str, path: Path) -> np.ndarray:
    if arr.shape[0] != 1:
        raise SourceError(f"{path}: {name} must be one row, has {arr.shape[0]}")
    return arr[0]


def read_source(path: str | Path) -> Source:
    """Read and check one ``MC_AC*.m`` file.

    Raises:
        SourceError: unreadable file, a missing or malformed assignment, a non-number or NaN, an axis that
            does not strictly increase, a table that does not match the axes, an efficiency outside (0, 1] where
            the source uses it (speed > 0 and torque > 0), a maximum-torque curve that is not positive.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="latin-1")
    except OSError as exc:
        raise SourceError(f"{path}: cannot read ({exc})") from None
    code = _strip_comments(text)
    env: dict[str, np.ndarray] = {}
    speed = _vector(_value(code, "mc_map_spd", path, env), "mc_map_spd", path)
    torque = _vector(_value(code, "mc_map_trq", path, env), "mc_map_trq", path)
    eff = _value(code, "mc_eff_map", path, env)
    t_max = _vector(_value(code, "mc_max_trq", path, env), "mc_max_trq", path)
    for name, axis, unit in (("mc_map_spd", speed, "rad/s"), ("mc_map_trq", torque, "N m")):
        bad = np.flatnonzero(np.diff(axis) <= 0.0)
        if bad.size:
            k = int(bad[0])
            raise SourceError(f"{path}: {name} entry {k + 2} ({axis[k + 1]:.4g} {unit}) does not increase on entry "
                              f"{k + 1} ({axis[k]:.4g} {unit})")
    if eff.shape != (speed.size, torque.size):
        raise SourceError(f"{path}: mc_eff_map is {eff.shape[0]} x {eff.shape[1]}, the axes need "
                          f"{speed.size} x {torque.size} (speeds x torques)")
    if t_max.size != speed.size:
        raise SourceError(f"{path}: mc_max_trq has {t_max.size} entries, mc_map_spd {speed.size}")
    if speed[0] != 0.0 or not (speed.size >= 2):
        raise SourceError(f"{path}: mc_map_spd must start at 0 rad/s and have another speed")
    pos_s, pos_t = speed > 0.0, torque > 0.0
    if not pos_t.any():
        raise SourceError(f"{path}: mc_map_trq has no positive torque")
    used = eff[np.ix_(pos_s, pos_t)]
    bad = np.argwhere(~((used > 0.0) & (used <= 1.0)))
    if bad.size:
        i, j = bad[0]
        s, t = speed[pos_s][i], torque[pos_t][j]
        raise SourceError(f"{path}: mc_eff_map at speed {s:.4g} rad/s, torque {t:g} N m: efficiency "
                          f"{float(used[i, j])!r} is outside (0, 1]")
    if np.any(t_max <= 0.0):
        k = int(np.argmax(t_max <= 0.0))
        raise SourceError(f"{path}: mc_max_trq entry {k + 1}: {t_max[k]:g} N m, must be > 0")
    m = re.search(r"(?m)^\s*mc_description\s*=\s*'([^']*)'", text)
    return Source(path, path.stem, m.group(1) if m else path.stem, speed, torque, eff, t_max)


# ---------------------------------------------------------------------------------------------------- converting


def source_losses(src: Source) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The loss on the whole grid in the source's units, extended as the source file extends it (steps 1-2).

    Returns:
        (speeds [rad/s], torques [N m] = -positive mirrored, 0, positive, loss [W] (speeds x torques)).
    """
    pos_s, pos_t = src.speed_rad_s > 0.0, src.torque_nm > 0.0
    t_pos = src.torque_nm[pos_t]
    w_pos = src.speed_rad_s[pos_s]
    eta = src.efficiency[np.ix_(pos_s, pos_t)]
    loss = (1.0 / eta - 1.0) * t_pos[None, :] * w_pos[:, None]
    loss = np.hstack([loss[:, ::-1], loss[:, :1], loss])  # symmetric in torque; zero torque = lowest positive
    loss = np.vstack([loss[:1], loss])  # zero speed = lowest positive speed
    torques = np.concatenate([-t_pos[::-1], [0.0], t_pos])
    speeds = np.concatenate([[0.0], w_pos])
    return speeds, torques, loss


def scale_factors(src: Source, peak_torque_nm: float, peak_power_w: float) -> tuple[float, float]:
    """(k_T, k_w) of the stated rule (step 3)."""
    k_t = peak_torque_nm / src.peak_torque_nm
    base_van = peak_power_w / peak_torque_nm
    base_src = src.peak_power_w / src.peak_torque_nm
    return k_t, base_van / base_src


def convert(src: Source, peak_torque_nm: float, peak_power_w: float):  # noqa: ANN201 - MotorMap
    """The source scaled to the van: a :class:`twin.physics.motor.MotorMap`."""
    from twin.physics.motor import MotorMap

    speeds, torques, loss = source_losses(src)
    k_t, k_w = scale_factors(src, peak_torque_nm, peak_power_w)
    return MotorMap(speeds * k_w, torques * k_t, loss * (k_t * k_w), source=f"{src.name} scaled to the van")


def _git_blob(data: bytes) -> str:
    return hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest()


def provenance(src: Source, peak_torque_nm: float, peak_power_w: float, params_name: str) -> str:
    """The comment block at the top of a converted CSV."""
    k_t, k_w = scale_factors(src, peak_torque_nm, peak_power_w)
    data = src.path.read_bytes()
    speeds, torques, _ = source_losses(src)
    return "\n".join([
        f"Measured induction motor/inverter map {src.name.lower()}, scaled to the GMTA-E1 van's envelope.",
        f"GENERATED by models/van/maps/convert.py from {src.name}.m (this folder; {len(data)} bytes, git blob "
        f"{_git_blob(data)}); do not edit by hand.",
        f"Source: '{src.description}', public data file of NREL's vehicle simulator; provenance: "
        "models/van/maps/README.md.",
        "Copyright (C) 2002-2011 Alliance for Sustainable Energy, LLC, Inc. All Rights Reserved. Derived data,",
        "distributed under the permission notice in models/van/maps/ADVISOR-license.txt (which travels with it).",
        f"Rule: {RULE}.",
        f"Source: peak torque {src.peak_torque_nm:g} N m, peak power {src.peak_power_w:.1f} W (of its max-torque "
        f"curve); van ({params_name}): {peak_torque_nm:g} N m, {peak_power_w:g} W.",
        f"k_T = {k_t!r}, k_w = {k_w!r}. Grid: {speeds.size} speeds 0..{speeds[-1] * k_w:.2f} rad/s x "
        f"{torques.size} torques {torques[0] * k_t:.2f}..{torques[-1] * k_t:.2f} N m.",
        "Beyond the grid (e.g. above its top speed) the twin holds the loss of the nearest edge.",
        "Columns: speed_rad_s = shaft speed [rad/s]; torque_nm = shaft torque [N m], + motoring / - generating;",
        "loss_w = motor + inverter loss [W] (>= 0), P_elec = T*w + loss_w.",
    ])


def target_name(name: str) -> str:
    """File name of the converted map of source `name` (``MC_AC25`` -> ``mc_ac25.csv``)."""
    return f"{name.lower()}.csv"


def main(argv: list[str] | None = None) -> int:
    """Convert (or --check) the maps; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", metavar="NAME", help=f"sources (default: {' '.join(SOURCES)})")
    parser.add_argument("--params", type=Path, default=HERE.parent / "params.yaml",
                        help="parameter file with the van's motor.peak_torque_nm and motor.peak_power_w "
                             "(default models/van/params.yaml)")
    parser.add_argument("--src-dir", type=Path, default=HERE, help="folder of the MC_AC*.m files (default: here)")
    parser.add_argument("--out-dir", type=Path, default=HERE, help="folder for the CSVs (default: here)")
    parser.add_argument("--force", action="store_true", help="replace CSVs that exist")
    parser.add_argument("--check", action="store_true", help="write nothing; compare with the CSVs in --out-dir")
    args = parser.parse_args(argv)

    from twin.config import load_vehicle
    from twin.errors import TwinInputError
    from twin.physics.motor import MotorMap

    names = args.names or list(SOURCES)
    try:
        unknown = [n for n in names if n not in SOURCES]
        if unknown:
            raise SourceError(f"unknown source {unknown[0]!r}; known: {', '.join(SOURCES)}")
        motor = load_vehicle(args.params).motor
        maps = []
        for n in names:  # read and convert everything before writing anything
            src = read_source(args.src_dir / f"{n}.m")
            maps.append((src, convert(src, motor.peak_torque_nm, motor.peak_power_w)))
        if not args.check and not args.out_dir.is_dir():
            raise SourceError(f"{args.out_dir}: output folder does not exist")
        if not args.check and not args.force:
            there = [args.out_dir / target_name(s.name) for s, _ in maps
                     if (args.out_dir / target_name(s.name)).exists()]
            if there:
                raise SourceError(f"{there[0]} exists; pass --force to replace it")
    except (SourceError, TwinInputError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    status = 0
    for src, m in maps:
        dest = args.out_dir / target_name(src.name)
        k_t, k_w = scale_factors(src, motor.peak_torque_nm, motor.peak_power_w)
        if args.check:
            try:
                shipped = MotorMap.from_csv(dest)
            except TwinInputError as exc:
                print(f"{dest}: {exc}")
                status = 1
                continue
            same = all(np.array_equal(getattr(shipped, a), getattr(m, a))
                       for a in ("speed_rad_s", "torque_nm", "loss_grid_w"))
            print(f"{dest.name}: {'matches' if same else 'DIFFERS from'} {src.name}.m scaled by k_T {k_t:.4f}, "
                  f"k_w {k_w:.4f}")
            status = status or (0 if same else 1)
            continue
        m.to_csv(dest, comment=provenance(src, motor.peak_torque_nm, motor.peak_power_w, args.params.name))
        print(f"wrote {dest} ({m.speed_rad_s.size} x {m.torque_nm.size}; k_T {k_t:.4f}, k_w {k_w:.4f}; "
              f"top speed {m.speed_rad_s[-1]:.1f} rad/s)")
    return status


if __name__ == "__main__":
    sys.exit(main())
