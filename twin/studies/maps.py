"""The shipped motor maps by name, a study run over several of them, and the study's answer as a band across them.

The study's question (does the 3.54 axle save energy against 4.3?) depends on the shape of the motor's loss
map, which the study does not give. The twin ships its own loss-model map (``models/van/motor_map.csv``,
name ``loss-model``) and measured induction motor/inverter maps scaled to the van (``models/van/maps/*.csv``,
named by their file: ``mc_ac25``, ``mc_ac30``, ``mc_ac83``; provenance and scaling rule in
``models/van/maps/README.md``). `twin sweep`, `twin compare` and `twin report` take ``--maps all`` or
``--maps NAME,...``; a single run selects a map with ``--set motor.map_file=maps/mc_ac25.csv``.

The answer, per cycle, is the saving of the short axle over the long one,
``saving_pct = 100 (E_4.3 - E_3.54) / E_3.54`` with ``E`` the net energy at the battery terminals over the
whole cycle (what a meter on the test bench reads; the study's "energy increase on the original ratio"), and
the band is its lowest and highest value over the measured maps, each with the map that gives it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from twin.config import VehicleParams
from twin.errors import TwinInputError, param

LOSS_MODEL = "loss-model"
"""Name of the twin's own map: the induction loss model of twin/physics/motor.py (models/van/motor_map.csv)."""

ALL = "all"
LONG_RATIO, SHORT_RATIO = 4.3, 3.54
"""The study's axles: the original (long) final ratio and the improved (short) one."""

ENERGY_KEY = "energy_battery_terminal_net_wh"
BASIS = "net energy at the battery terminals over the whole cycle"


def shipped_maps() -> dict[str, Path]:
    """Every shipped map by name: ``loss-model`` first, then ``models/van/maps/*.csv`` by file stem."""
    from twin.resources import data_root

    van = data_root() / "models" / "van"
    out = {LOSS_MODEL: van / "motor_map.csv"}
    for p in sorted((van / "maps").glob("*.csv")):
        out[p.stem] = p
    return out


def measured(names: Sequence[str]) -> list[str]:
    """The measured maps among `names` (every shipped map but the loss model's)."""
    return [n for n in names if n != LOSS_MODEL]


def parse_maps(text: str) -> list[str]:
    """``all`` or a comma list of shipped map names, in the order given.

    Raises:
        TwinInputError: an empty item, an unknown name (the message lists the known ones), a name twice.
    """
    known = shipped_maps()
    items = [s.strip() for s in str(text).split(",")]
    if not any(items) or any(not s for s in items):
        raise TwinInputError(f"{param('maps')} expects 'all' or a comma list of map names ({', '.join(known)}), got {text!r}")
    if items == [ALL]:
        return list(known)
    for n in items:
        if n not in known:
            raise TwinInputError(f"{param('maps')}: unknown map {n!r}; shipped maps: {', '.join(known)} (or 'all'); "
                                 f"another file: {param('overrides')} motor.map_file=PATH")
    if len(set(items)) != len(items):
        dup = next(n for n in items if items.count(n) > 1)
        raise TwinInputError(f"{param('maps')}: map {dup!r} is given twice")
    return items


def with_map(params: VehicleParams, name: str) -> VehicleParams:
    """`params` with the shipped map `name` as its loss map (``motor.loss_source: map``)."""
    from twin.config import apply_overrides

    path = shipped_maps()[name]
    return apply_overrides(params, ["motor.loss_source=map", f"motor.map_file={path}"])


def params_per_map(params: VehicleParams, names: Sequence[str]) -> dict[str, VehicleParams]:
    """One parameter set per map name, each map read and checked now (bad input before any work or output)."""
    from twin.components import motor_loss_map

    out = {}
    for n in names:
        p = with_map(params, n)
        motor_loss_map(p)
        out[n] = p
    return out


# ----------------------------------------------------------------------------------------------- the band


def saving_pct(energy_long_wh: float, energy_short_wh: float) -> float:
    """Saving of the short axle over the long one [%]: ``100 (E_long - E_short) / E_short`` (the study's
    "energy increase on the original ratio"); positive when the short axle uses less."""
    return 100.0 * (energy_long_wh - energy_short_wh) / energy_short_wh


def band(energies: Mapping[str, Mapping[str, Mapping[float, float]]], study: Any = None) -> dict[str, Any]:
    """The saving per map and cycle, and its band over the measured maps.

    Args:
        energies: ``{map: {cycle: {final_ratio: energy [Wh]}}}``, each holding 4.3 and 3.54.
        study: the study's figures (`twin.config.StudyFigures`), set beside the band; None: left out.

    Returns:
        ``{"basis", "maps", "measured", "study_range_pct", "cycles": {cycle: {"saving_pct": {map: %},
        "saving_wh": {map: Wh}, "low": {"map", "saving_pct"} | None, "high": ..., "loss_model_pct": % | None,
        "study_pct": % | None}}}``; low/high are None when no measured map was run.
    """
    names = list(energies)
    meas = measured(names)
    cycles = list(dict.fromkeys(c for n in names for c in energies[n]))
    out_cycles: dict[str, Any] = {}
    for c in cycles:
        pct, wh = {}, {}
        for n in names:
            e = energies[n].get(c)
            if e is None:
                continue
            pct[n] = saving_pct(e[LONG_RATIO], e[SHORT_RATIO])
            wh[n] = e[LONG_RATIO] - e[SHORT_RATIO]
        ends = sorted((pct[n], n) for n in meas if n in pct)
        out_cycles[c] = {
            "saving_pct": pct, "saving_wh": wh,
            "low": {"map": ends[0][1], "saving_pct": ends[0][0]} if ends else None,
            "high": {"map": ends[-1][1], "saving_pct": ends[-1][0]} if ends else None,
            "loss_model_pct": pct.get(LOSS_MODEL),
            "study_pct": (study.saving_pct.get(c) if study is not None else None),
        }
    return {"basis": BASIS, "ratios": [LONG_RATIO, SHORT_RATIO], "maps": names, "measured": meas,
            "study_range_pct": list(study.saving_range_pct) if study is not None else None, "cycles": out_cycles}


def energies_from_sweeps(sweeps: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, dict[float, float]]]:
    """``{map: {cycle: {ratio: terminal energy}}}`` from `twin.studies.sweep.run_sweep` results per map (only
    when the sweep holds both 4.3 and 3.54; else {})."""
    out: dict[str, dict[str, dict[float, float]]] = {}
    for name, sw in sweeps.items():
        if not {LONG_RATIO, SHORT_RATIO} <= set(sw["final_ratios"]):
            return {}
        out[name] = {c: {p["fr"]: p[ENERGY_KEY] for p in res["points"] if p["fr"] in (LONG_RATIO, SHORT_RATIO)}
                     for c, res in sw["cycles"].items()}
    return out


def band_rows(b: Mapping[str, Any], labels: Mapping[str, str] | None = None) -> tuple[list[str], list[list[Any]]]:
    """The band as a table: a head and one row per cycle (texts and floats, for text or HTML)."""
    labels = labels or {}
    head = ["cycle", "study (test) [%]", f"{LOSS_MODEL} [%]", "lowest, measured maps [%]", "map",
            "highest, measured maps [%]", "map", *(f"{n} [%]" for n in b["measured"])]
    rows = []
    for c, v in b["cycles"].items():
        lo, hi = v["low"], v["high"]
        rows.append([labels.get(c, c), v["study_pct"], v["loss_model_pct"], lo and lo["saving_pct"],
                     lo and lo["map"], hi and hi["saving_pct"], hi and hi["map"],
                     *(v["saving_pct"].get(n) for n in b["measured"])])
    return head, rows


def band_text(b: Mapping[str, Any], labels: Mapping[str, str] | None = None) -> list[str]:
    """The band in words, one sentence per cycle, and the study's figure beside it."""
    labels = labels or {}
    out = []
    for c, v in b["cycles"].items():
        lo, hi = v["low"], v["high"]
        parts = []
        if lo is not None:
            parts.append(f"{lo['saving_pct']:+.2f} % ({lo['map']}) to {hi['saving_pct']:+.2f} % ({hi['map']}) over "
                         f"the {len(b['measured'])} measured map(s)")
        if v["loss_model_pct"] is not None:
            parts.append(f"{v['loss_model_pct']:+.2f} % with the {LOSS_MODEL} map")
        if v["study_pct"] is not None:
            where = ("inside" if lo is not None and lo["saving_pct"] <= v["study_pct"] <= hi["saving_pct"]
                     else "outside" if lo is not None else "")
            parts.append(f"the study measured {v['study_pct']:+.2f} %" + (f" ({where} the band)" if where else ""))
        out.append(f"{labels.get(c, c)}: saving of {SHORT_RATIO:g} over {LONG_RATIO:g} " + "; ".join(parts) + ".")
    if b.get("study_range_pct"):
        lo_s, hi_s = b["study_range_pct"]
        out.append(f"The study states savings of {lo_s:g} % to {hi_s:g} % overall; basis here: {b['basis']}.")
    return out


def format_band(b: Mapping[str, Any], labels: Mapping[str, str] | None = None) -> str:
    """The band as a plain-text table and its sentences."""
    head, rows = band_rows(b, labels)

    def cell(x: Any) -> str:
        return "-" if x is None else f"{x:+.2f}" if isinstance(x, float) else str(x)

    cells = [[cell(x) for x in r] for r in rows]
    widths = [max(len(h), *(len(r[k]) for r in cells)) for k, h in enumerate(head)]
    lines = [f"saving of {SHORT_RATIO:g} over {LONG_RATIO:g} per motor map ({b['basis']}):",
             "  " + "  ".join(h.rjust(w) for h, w in zip(head, widths))]
    lines += ["  " + "  ".join(x.rjust(w) for x, w in zip(r, widths)) for r in cells]
    return "\n".join(lines + ["  " + s for s in band_text(b, labels)])
