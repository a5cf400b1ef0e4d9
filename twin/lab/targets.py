"""Scalar targets: measured figures that are not time series, and the twin's value of each.

A targets file (YAML) lists figures such as the battery energy of a cycle at one final ratio, the
saving of one ratio against another, the powertrain efficiency at a constant speed in a gear or the
top speed, each with its uncertainty ``sigma``::

    figures_file: study_figures.yaml     # optional: where `figure:` references are looked up
    targets:
      - kind: saving_wh                  # one of KINDS
        cycle: nedc
        fr_from: 4.3
        fr_to: 3.54
        value: 10.76                     # or figure: [saving_wh, nedc] (an entry of figures_file)
        sigma: 5.4
        side: equal                      # equal | at_most | at_least | within ([low, high])
        source: Sec. 7.4                 # optional text: name, source, note
    not_used:                            # optional: figures of figures_file that are no target, and why
      - {figure: max_torque_nm, why: "..."}

The model value of each target is computed with the backward model, as the studies compute it
(`twin.runs.steady_point` for constant speeds, `twin.powertrain.top_speed_mps` for top
speeds; cycles from full charge, the parameter set's gear strategy, at the terminals of the pack =
what a meter on it reads). The residual is (model - target) / sigma; a one-sided target (`at_most`,
`at_least`) or a range (`within`) has residual 0 on its allowed side. A target the twin cannot
evaluate (no listed gear holds the speed) gets the residual `NOT_EVALUABLE_SIGMA`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from twin.config import StudyFigures, VehicleParams, read_yaml, study_figures_from_mapping
from twin.errors import TwinInputError

KINDS: dict[str, dict[str, str]] = {
    "cycle_energy_wh": {"cycle": "cycle", "fr": "ratio"},
    "soc_end_pct": {"cycle": "cycle", "fr": "ratio"},
    "saving_wh": {"cycle": "cycle", "fr_from": "ratio", "fr_to": "ratio"},
    "saving_pct": {"cycle": "cycle", "fr_from": "ratio", "fr_to": "ratio"},
    "efficiency_pct": {"speed_kmh": "speed", "gear": "gears", "fr": "ratio"},
    "top_speed_kmh": {"gear": "gear_or_best", "fr": "ratio"},
}
"""Each kind and its fields (field -> type). Meanings:

cycle_energy_wh: net battery energy at the terminals over one cycle from full charge [Wh].
soc_end_pct: state of charge at the end of that cycle [%].
saving_wh: cycle energy at fr_from minus at fr_to [Wh].
saving_pct: that saving in per cent of the energy at fr_to (the study's "energy increase on the original
    ratio", Sec. 7.4) [%].
efficiency_pct: wheel energy / battery terminal energy over one minute at a constant speed, level, in
    `gear` (one gear, a list: the most efficient of those that hold the speed, or `tested`: the gears
    the figures file's `gears_by_speed_kph` lists for that speed) [%].
top_speed_kmh: the largest speed the motor holds against the road load (`loaded: true`, the default) or
    with the dyno unloaded (`loaded: false`), in `gear` or the `best` gear [km/h].
"""
OPTIONAL_FIELDS = {"top_speed_kmh": {"loaded": True}}
COMMON_FIELDS = ("kind", "name", "value", "figure", "sigma", "side", "source", "note")
SIDES = ("equal", "at_most", "at_least", "within")
NOT_EVALUABLE_SIGMA = 10.0
"""Residual of a target the parameter set cannot produce (no listed gear holds the speed)."""
MET_SIGMAS = (1.0, 2.0)
"""A target is met within 1 sigma, within 2 sigma, or not ('no')."""
MAX_TARGETS = 500


@dataclass(frozen=True)
class Target:
    """One scalar target: its kind and conditions, the allowed interval [lo, hi] and sigma."""

    index: int
    kind: str
    fields: dict[str, Any]
    lo: float
    hi: float
    sigma: float
    side: str
    name: str
    source: str = ""
    note: str = ""
    figure: tuple[Any, ...] | None = None

    def target_text(self) -> str:
        """The target as printed: '117', '<= 30', '>= 60', '3 .. 8'."""
        if self.side == "equal":
            return f"{self.lo:g}"
        if self.side == "at_most":
            return f"<= {self.hi:g}"
        if self.side == "at_least":
            return f">= {self.lo:g}"
        return f"{self.lo:g} .. {self.hi:g}"

    def residual(self, model: float | None) -> float:
        """(model - target) / sigma, 0 inside the allowed interval; NOT_EVALUABLE_SIGMA without a value."""
        if model is None or not math.isfinite(model):
            return NOT_EVALUABLE_SIGMA
        if model > self.hi:
            return (model - self.hi) / self.sigma
        if model < self.lo:
            return (model - self.lo) / self.sigma
        return 0.0


@dataclass(frozen=True)
class TargetSet:
    """The targets of one file, in file order."""

    source: str
    targets: tuple[Target, ...]
    not_used: tuple[dict[str, str], ...] = field(default_factory=tuple)
    figures_path: str | None = None


def met_text(residual: float) -> str:
    """'1 sigma', '2 sigma' or 'no' (|residual| within MET_SIGMAS)."""
    for k in MET_SIGMAS:
        if abs(residual) <= k:
            return f"{k:g} sigma"
    return "no"


def met_summary(rows: list[dict[str, Any]]) -> str:
    """'met: A of N within 1 sigma, B within 2 sigma' of `table` rows."""
    within = [sum(abs(r["residual_sigma"]) <= k for r in rows) for k in MET_SIGMAS]
    return (f"met: {within[0]} of {len(rows)} within {MET_SIGMAS[0]:g} sigma, {within[1]} within "
            f"{MET_SIGMAS[1]:g} sigma")


# ------------------------------------------------------------------------------------------------ reading


def _number(where: str, name: str, x: Any, positive: bool = False) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        raise TwinInputError(f"{where}: {name} must be a number, got {x!r}")
    if positive and not x > 0:
        raise TwinInputError(f"{where}: {name} must be > 0, got {x:g}")
    return float(x)


def _gear(where: str, name: str, x: Any, n_gears: int | None) -> int:
    if isinstance(x, bool) or not isinstance(x, int) or x < 1:
        raise TwinInputError(f"{where}: {name} must be a gear number >= 1, got {x!r}")
    if n_gears is not None and x > n_gears:
        raise TwinInputError(f"{where}: {name} {x} does not exist (the gearbox has {n_gears} gears)")
    return int(x)


def _field_value(where: str, name: str, typ: str, x: Any, n_gears: int | None) -> Any:
    """One kind field, checked and normalised."""
    if typ == "cycle":
        if not isinstance(x, str) or not x.strip():
            raise TwinInputError(f"{where}: {name} must name a cycle, got {x!r}")
        from twin.cycles import load_cycle

        load_cycle(x)  # an unknown cycle is refused now, not in the middle of a fit
        return x.strip()
    if typ == "ratio":
        return _number(where, name, x, positive=True)
    if typ == "speed":
        v = _number(where, name, x, positive=True)
        from twin.limits import MAX_SPEED_KMH

        if v > MAX_SPEED_KMH:
            raise TwinInputError(f"{where}: {name} {v:g} km/h is above {MAX_SPEED_KMH:g} km/h")
        return v
    if typ == "gears":
        if x == "tested":
            return x  # resolved against the figures file by parse_target
        gears = x if isinstance(x, list) else [x]
        if not gears:
            raise TwinInputError(f"{where}: {name} must be a gear or a list of gears, got []")
        return tuple(_gear(where, name, g, n_gears) for g in gears)
    if typ == "gear_or_best":
        return "best" if x == "best" else _gear(where, name, x, n_gears)
    if typ == "bool":
        if not isinstance(x, bool):
            raise TwinInputError(f"{where}: {name} must be true or false, got {x!r}")
        return x
    raise AssertionError(typ)


def _figure_value(where: str, ref: Any, figures: StudyFigures | None, figures_path: str | None) -> tuple[Any, tuple]:
    """The value a `figure:` reference names: an entry of the figures file, then keys into it."""
    if figures is None:
        raise TwinInputError(f"{where}: 'figure' needs 'figures_file' at the top of the targets file")
    path = tuple(ref) if isinstance(ref, list) else (ref,)
    if not path or not isinstance(path[0], str):
        raise TwinInputError(f"{where}: figure must be an entry name or [entry, key, ...], got {ref!r}")
    if not hasattr(figures, path[0]) or path[0].startswith("_"):
        raise TwinInputError(f"{where}: figure {path[0]!r} is not an entry of {figures_path}")
    node: Any = getattr(figures, path[0])
    for key in path[1:]:
        if not isinstance(node, dict) or key not in node:
            raise TwinInputError(f"{where}: figure {list(path)!r}: no key {key!r} in {figures_path}")
        node = node[key]
    return node, path


def _interval(where: str, side: str, value: Any) -> tuple[float, float]:
    if side == "within":
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            raise TwinInputError(f"{where}: side 'within' needs a value [low, high], got {value!r}")
        lo, hi = (_number(where, "value", v) for v in value)
        if not lo < hi:
            raise TwinInputError(f"{where}: side 'within' needs low < high, got [{lo:g}, {hi:g}]")
        return lo, hi
    v = _number(where, "value", value)
    return {"equal": (v, v), "at_most": (-math.inf, v), "at_least": (v, math.inf)}[side]


def _label(kind: str, f: dict[str, Any]) -> str:
    if kind in ("saving_wh", "saving_pct"):
        return f"{kind} {f['cycle']} {f['fr_from']:g}->{f['fr_to']:g}"
    if kind in ("cycle_energy_wh", "soc_end_pct"):
        return f"{kind} {f['cycle']} fr {f['fr']:g}"
    if kind == "efficiency_pct":
        return f"{kind} {f['speed_kmh']:g} km/h gear {','.join(map(str, f['gear']))} fr {f['fr']:g}"
    return f"{kind} gear {f['gear']} fr {f['fr']:g}" + ("" if f["loaded"] else " unloaded")


def parse_target(raw: Any, index: int, where: str, figures: StudyFigures | None = None,
                 figures_path: str | None = None, n_gears: int | None = None) -> Target:
    """One target entry (a mapping) checked into a Target; `index` counts from 1."""
    here = f"{where}: target {index}"
    if not isinstance(raw, dict):
        raise TwinInputError(f"{here} must be a mapping with a 'kind'")
    kind = raw.get("kind")
    if kind not in KINDS:
        raise TwinInputError(f"{here}: unknown kind {kind!r} (known: {', '.join(KINDS)})")
    here = f"{here} ({kind})"
    spec = {**KINDS[kind], **{k: "bool" for k in OPTIONAL_FIELDS.get(kind, {})}}
    unknown = sorted(set(raw) - set(spec) - set(COMMON_FIELDS))
    if unknown:
        raise TwinInputError(f"{here}: unknown field {unknown[0]!r} (fields of {kind}: "
                             f"{', '.join([*spec, 'value or figure', 'sigma', 'side', 'name', 'source', 'note'])})")
    for name in [*KINDS[kind], "sigma"]:
        if name not in raw:
            raise TwinInputError(f"{here}: missing field {name!r}")
    if ("value" in raw) == ("figure" in raw):
        raise TwinInputError(f"{here}: give exactly one of 'value' and 'figure'")
    fields = {name: _field_value(here, name, typ, raw[name], n_gears) for name, typ in KINDS[kind].items()}
    for name, default in OPTIONAL_FIELDS.get(kind, {}).items():
        fields[name] = _field_value(here, name, "bool", raw.get(name, default), n_gears)
    if fields.get("gear") == "tested":
        if figures is None:
            raise TwinInputError(f"{here}: gear 'tested' needs 'figures_file' at the top of the targets file")
        tested = figures.gears_by_speed_kph.get(fields["speed_kmh"])
        if not tested:
            raise TwinInputError(f"{here}: {figures_path} lists no tested gears at {fields['speed_kmh']:g} km/h "
                                 f"(gears_by_speed_kph)")
        fields["gear"] = tuple(_gear(here, "gear", g, n_gears) for g in tested)
    if kind in ("saving_wh", "saving_pct") and fields["fr_from"] == fields["fr_to"]:
        raise TwinInputError(f"{here}: fr_from and fr_to must differ")
    side = raw.get("side", "equal")
    if side not in SIDES:
        raise TwinInputError(f"{here}: side must be one of {', '.join(SIDES)}, got {side!r}")
    figure = None
    value = raw.get("value")
    if "figure" in raw:
        value, figure = _figure_value(here, raw["figure"], figures, figures_path)
    lo, hi = _interval(here, side, value)
    sigma = _number(here, "sigma", raw["sigma"], positive=True)
    text = {}
    for name in ("name", "source", "note"):
        x = raw.get(name, "")
        if not isinstance(x, str):
            raise TwinInputError(f"{here}: {name} must be text, got {x!r}")
        text[name] = x.strip()
    return Target(index=index, kind=kind, fields=fields, lo=lo, hi=hi, sigma=sigma, side=side,
                  name=text["name"] or _label(kind, fields), source=text["source"], note=text["note"], figure=figure)


def targets_from_mapping(raw: Any, where: str, base_dir: Path | None = None,
                         params: VehicleParams | None = None) -> TargetSet:
    """A targets file's mapping checked into a TargetSet (`params`: check gears against its gearbox)."""
    if not isinstance(raw, dict):
        raise TwinInputError(f"{where}: must hold a mapping with a list 'targets'")
    unknown = sorted(set(raw) - {"figures_file", "targets", "not_used"})
    if unknown:
        raise TwinInputError(f"{where}: unknown key {unknown[0]!r} (keys: figures_file, targets, not_used)")
    figures = figures_path = None
    if raw.get("figures_file") is not None:
        name = raw["figures_file"]
        if not isinstance(name, str) or not name.strip():
            raise TwinInputError(f"{where}: figures_file must name a study-figures YAML file")
        path = (Path(base_dir or ".") / name).resolve()
        figures_path = str(path)
        figures = study_figures_from_mapping(read_yaml(path, "study figures file", number_keys=True), figures_path)
    items = raw.get("targets")
    if not isinstance(items, list) or not items:
        raise TwinInputError(f"{where}: 'targets' must be a non-empty list")
    if len(items) > MAX_TARGETS:
        raise TwinInputError(f"{where}: {len(items)} targets, at most {MAX_TARGETS}")
    n_gears = len(params.driveline.gear_ratios) if params is not None else None
    targets = tuple(parse_target(t, k, where, figures, figures_path, n_gears) for k, t in enumerate(items, start=1))
    not_used = raw.get("not_used") or []
    if not isinstance(not_used, list):
        raise TwinInputError(f"{where}: 'not_used' must be a list of {{figure, why}}")
    checked = []
    for k, entry in enumerate(not_used, start=1):
        if (not isinstance(entry, dict) or set(entry) != {"figure", "why"} or not isinstance(entry["why"], str)
                or not entry["why"].strip()):
            raise TwinInputError(f"{where}: not_used entry {k} must be {{figure: NAME, why: TEXT}}")
        _figure_value(f"{where}: not_used entry {k}", entry["figure"], figures, figures_path)
        checked.append({"figure": entry["figure"], "why": entry["why"].strip()})
    return TargetSet(source=where, targets=targets, not_used=tuple(checked), figures_path=figures_path)


def load_targets(path: str | Path, params: VehicleParams | None = None) -> TargetSet:
    """Read and check a targets file (TwinInputError, one line, on anything wrong)."""
    p = Path(path)
    raw = read_yaml(p, "targets file", number_keys=True)
    return targets_from_mapping(raw, f"targets file '{p}'", p.resolve().parent, params)


# ------------------------------------------------------------------------------------------------ evaluation


class _Runs:
    """The runs the targets need for one parameter set, each done once."""

    def __init__(self, params: VehicleParams) -> None:
        self.params = params
        self._cycles: dict[tuple[str, float], dict[str, Any]] = {}
        self._steady: dict[tuple[float, float, int], dict[str, Any]] = {}

    def cycle(self, name: str, fr: float) -> dict[str, Any]:
        key = (name, fr)
        if key not in self._cycles:
            from twin.cycles import load_cycle
            from twin.runs import run_model

            self._cycles[key] = run_model("backward", self.params.with_final_ratio(fr), load_cycle(name)).summary
        return self._cycles[key]

    def energy_wh(self, name: str, fr: float) -> float:
        return float(self.cycle(name, fr)["energy_battery_terminal_net_wh"])

    def steady(self, speed_kmh: float, gear: int, fr: float) -> dict[str, Any]:
        key = (speed_kmh, fr, gear)
        if key not in self._steady:
            from twin.runs import steady_point

            self._steady[key] = steady_point("backward", self.params.with_final_ratio(fr), speed_kmh, gear)
        return self._steady[key]


def top_speed_kmh(params: VehicleParams, gear: int | str, loaded: bool = True) -> float:
    """Top speed in a gear (or the best gear), refined between the search's grid points
    (`twin.powertrain.top_speed_mps`) so that it moves smoothly with the parameters."""
    from twin.components import build_components
    from twin.powertrain import top_speed_mps
    from twin.units import MPS_TO_KPH

    c = build_components(params)
    gears = range(1, c.n_gears + 1) if gear == "best" else (int(gear),)
    return max(top_speed_mps(params, float(c.ratios[g - 1]), loaded, refine=True) for g in gears) * MPS_TO_KPH


def model_values(ts: TargetSet, params: VehicleParams) -> list[float | None]:
    """The twin's value of every target for one parameter set (None: it cannot produce it)."""
    runs = _Runs(params)
    out: list[float | None] = []
    for t in ts.targets:
        f = t.fields
        if t.kind == "cycle_energy_wh":
            out.append(runs.energy_wh(f["cycle"], f["fr"]))
        elif t.kind == "soc_end_pct":
            out.append(100.0 * float(runs.cycle(f["cycle"], f["fr"])["soc_end"]))
        elif t.kind in ("saving_wh", "saving_pct"):
            e_from, e_to = runs.energy_wh(f["cycle"], f["fr_from"]), runs.energy_wh(f["cycle"], f["fr_to"])
            out.append(e_from - e_to if t.kind == "saving_wh" else 100.0 * (e_from - e_to) / e_to)
        elif t.kind == "efficiency_pct":
            eff = [runs.steady(f["speed_kmh"], g, f["fr"])["efficiency"] for g in f["gear"]]
            ok = [e for e in eff if e is not None]
            out.append(100.0 * max(ok) if ok else None)
        elif t.kind == "top_speed_kmh":
            out.append(top_speed_kmh(params.with_final_ratio(f["fr"]), f["gear"], f["loaded"]))
        else:  # pragma: no cover - KINDS is checked on reading
            raise AssertionError(t.kind)
    return out


def residuals(ts: TargetSet, params: VehicleParams) -> np.ndarray:
    """(model - target) / sigma per target (0 on the allowed side of a one-sided target)."""
    return np.array([t.residual(m) for t, m in zip(ts.targets, model_values(ts, params))])


def table(ts: TargetSet, before: VehicleParams, after: VehicleParams | None = None) -> list[dict[str, Any]]:
    """One row per target: target, sigma, the model before (and after), the residual in sigmas and met."""
    m0 = model_values(ts, before)
    m1 = model_values(ts, after) if after is not None else m0
    rows = []
    for t, a, b in zip(ts.targets, m0, m1):
        r = t.residual(b)
        rows.append({"target": t.name, "kind": t.kind, "value": t.target_text(), "lo": t.lo, "hi": t.hi,
                     "sigma": t.sigma, "side": t.side, "source": t.source, "model_before": a, "model_after": b,
                     "residual_sigma": r, "met": met_text(r)})
    return rows


def format_table(rows: list[dict[str, Any]], with_before: bool = True) -> str:
    """The rows as text, one line per target (`met`: within 1 sigma, within 2 sigma, or no)."""
    def num(x: float | None) -> str:
        return f"{x:9.3f}" if x is not None else f"{'-':>9}"

    head = f"  {'target':<44} {'value':>12} {'sigma':>7}" + (f" {'before':>9}" if with_before else "")
    lines = [head + f" {'model':>9} {'r [sigma]':>9}  met"]
    for r in rows:
        lines.append(f"  {r['target']:<44} {r['value']:>12} {r['sigma']:7.3g}"
                     + (f" {num(r['model_before'])}" if with_before else "")
                     + f" {num(r['model_after'])} {r['residual_sigma']:+9.2f}  {r['met']}")
    return "\n".join(lines)


class TargetResiduals:
    """A residual block for `twin.lab.calibration.calibrate`: the targets' residuals for the fitted keys applied to
    `base` (the parameter set of the command line)."""

    def __init__(self, ts: TargetSet, base: VehicleParams) -> None:
        self.targets, self.base = ts, base

    def residuals(self, params: VehicleParams) -> np.ndarray:
        return residuals(self.targets, params)
