"""The study's question and the twin's answer in one table (`twin answer`, the report's first section).

The question (the study, Sec. 1 and 7.4): how much energy does the shorter axle 3.54 save against the
van's 4.3 on a standardized cycle? The answer, per cycle and for both models: the net energy at the
pack terminals (what a meter on the pack reads; the study measured at the pack) of 4.3 minus that of
3.54, in Wh and in per cent of the 3.54 energy (the study's "energy increase on the original ratio"),
beside the figures the study measured (`models/van/study_figures.yaml`: `saving_wh`, `saving_pct`,
`saving_range_pct`). The cells' energy (terminals + the pack's internal loss) gives a saving of its own,
a named row of the JSON, never the headline.

A run where the van does not follow the trace is marked: where both axles fall behind by the same
distance (within `sweep.CLOSEST_DISTANCE_TOL_M`) their energies still compare; otherwise the saving
is *not comparable* (one axle drove less of the cycle).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from twin.config import VehicleParams, load_study_figures
from twin.cycles import load_cycle
from twin.errors import TwinInputError
from twin.runs import run_model
from twin.studies import DEFAULT_SCENE, MODELS, check_model
from twin.studies.sweep import CLOSEST_DISTANCE_TOL_M, NOT_COMPARABLE

CYCLES = ("nedc", "wltc1", "wltc2", "wltc3b")
CYCLE_LABEL = {"nedc": "NEDC", "wltc1": "WLTC-1", "wltc2": "WLTC-2", "wltc3a": "WLTC-3a", "wltc3b": "WLTC-3b"}
BEHIND = "†"
"""The mark of a saving where both axles fall behind the trace by the same distance (the energies compare)."""


def question(base_fr: float, short_fr: float) -> str:
    """The study's question for its two axles (`final_ratios` of the study figures: 4.3 and 3.54)."""
    return (f"How much energy does the shorter final drive {short_fr:g} save against the van's {base_fr:g} on one "
            "cycle, measured at the pack terminals?")


def _run_pair(model: str, params: VehicleParams, cycle_name: str, fr: float, scene: str) -> dict[str, Any]:
    """One (model, cycle, ratio) run's figures (an executor task: a pure function of its arguments)."""
    s = run_model(model, params.with_final_ratio(fr), load_cycle(cycle_name), scene=scene).summary
    return {"energy_terminal_wh": float(s["energy_battery_terminal_net_wh"]),
            "energy_internal_wh": float(s["energy_battery_net_wh"]),
            "internal_loss_wh": float(s["losses_wh"]["battery"]),
            "consumption_wh_per_km": float(s["consumption_wh_per_km"]),
            "infeasible_s": float(s["trace"]["infeasible_s"]),
            "distance_deficit_m": float(s["trace"]["distance_deficit_m"]),
            "distance_km": float(s["distance_km"])}


def _saving(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """4.3 (a) against 3.54 (b): the savings and whether they compare."""
    d_def = abs(a["distance_deficit_m"] - b["distance_deficit_m"])
    follows = a["infeasible_s"] == 0.0 and b["infeasible_s"] == 0.0
    comparable = follows or d_def <= CLOSEST_DISTANCE_TOL_M
    return {"saving_wh": a["energy_terminal_wh"] - b["energy_terminal_wh"],
            "saving_pct": 100.0 * (a["energy_terminal_wh"] - b["energy_terminal_wh"]) / b["energy_terminal_wh"],
            "saving_internal_wh": a["energy_internal_wh"] - b["energy_internal_wh"],
            "saving_internal_pct": 100.0 * (a["energy_internal_wh"] - b["energy_internal_wh"])
            / b["energy_internal_wh"],
            "follows_trace": follows, "comparable": comparable, "distance_deficit_difference_m": d_def}


def run_answer(params: VehicleParams, cycles: Sequence[str] = CYCLES, models: Sequence[str] = MODELS,
               scene: str = DEFAULT_SCENE, executor: Any = None) -> dict[str, Any]:
    """The saving of 3.54 against 4.3 per cycle and model, at the terminals, beside the study's figures.

    Args:
        params: the van (its final ratio is replaced by 4.3 and 3.54).
        cycles: cycle names (default NEDC, WLTC-1, WLTC-2, WLTC-3b).
        models: 'backward' and/or 'forward'.
        scene: the forward model's scene.
        executor: runs the forward runs; None = a local pool on every core (serial for the backward model).

    Returns:
        ``{"question", "ratios", "models", "rows": [{"cycle", "label", "study": {...} | None,
        "<model>": {"4.3": {...}, "3.54": {...}, "saving_wh", "saving_pct", ..., "comparable"}}],
        "study_range_pct"}``.
    """
    models = list(models)
    if not models:
        raise TwinInputError("twin answer needs at least one model")
    for m in models:
        check_model(m)
    names = list(cycles)
    paper = load_study_figures(params)
    base_fr, short_fr = (float(x) for x in paper.final_ratios)
    tasks = [(m, params, c, fr, scene) for m in models for c in names for fr in (base_fr, short_fr)]
    if executor is None:
        from twin.executor import LocalExecutor, SerialExecutor

        executor = LocalExecutor(desc="answer") if "forward" in models else SerialExecutor()
    flat = executor.map(_run_pair, tasks)
    by = {(t[0], t[2], t[3]): r for t, r in zip(tasks, flat)}
    rows = []
    for c in names:
        row: dict[str, Any] = {"cycle": c, "label": CYCLE_LABEL.get(c, c),
                               "study": ({"saving_wh": paper.saving_wh[c], "saving_pct": paper.saving_pct.get(c)}
                                         if c in paper.saving_wh else None)}
        for m in models:
            a, b = by[(m, c, base_fr)], by[(m, c, short_fr)]
            row[m] = {f"{base_fr:g}": a, f"{short_fr:g}": b, **_saving(a, b)}
        rows.append(row)
    return {"question": question(base_fr, short_fr), "ratios": [base_fr, short_fr], "models": models, "rows": rows,
            "study_range_pct": list(paper.saving_range_pct),
            "energy": "net energy at the pack terminals (a meter on the pack); the cells' figures are the "
                      "'internal' entries"}


# ----------------------------------------------------------------------------------------------- output


def _cell(mr: dict[str, Any]) -> str:
    txt = f"{mr['saving_wh']:+.1f} Wh ({mr['saving_pct']:+.2f} %)"
    if not mr["comparable"]:
        return f"{txt}, {NOT_COMPARABLE}"
    if not mr["follows_trace"]:
        return f"{txt} {BEHIND}"
    return txt


def _off(mr: dict[str, Any], ka: str, kb: str) -> str:
    return f"{mr[ka]['infeasible_s']:.0f} / {mr[kb]['infeasible_s']:.0f}"


def table_rows(result: dict[str, Any]) -> tuple[list[str], list[list[str]]]:
    """The answer table as a header and rows of text cells (one row per cycle)."""
    ms = result["models"]
    ka, kb = (f"{x:g}" for x in result["ratios"])
    head = ["cycle", "study (test)"] + [f"twin, {m} model" for m in ms] + [
        f"{m}: energy {ka} → {kb} [Wh]" for m in ms] + [f"s off the trace, {ka} / {kb} (" + "; ".join(ms) + ")"]
    rows = []
    for r in result["rows"]:
        st = r["study"]
        study = (f"{st['saving_wh']:+g} Wh ({st['saving_pct']:+g} %)" if st and st["saving_pct"] is not None
                 else f"{st['saving_wh']:+g} Wh" if st else "–")
        rows.append([r["label"], study] + [_cell(r[m]) for m in ms]
                    + [f"{r[m][ka]['energy_terminal_wh']:.0f} → {r[m][kb]['energy_terminal_wh']:.0f}"
                       for m in ms]
                    + ["; ".join(_off(r[m], ka, kb) for m in ms)])
    return head, rows


def notes(result: dict[str, Any]) -> list[str]:
    """The lines under the table: what is measured, what the marks mean, the study's overall range."""
    lo, hi = result["study_range_pct"]
    ka, kb = (f"{x:g}" for x in result["ratios"])
    out = [f"Saving = energy of {ka} minus energy of {kb} over one whole cycle, net at the pack terminals; per cent "
           f"of the {kb} energy. The study states {lo:g} % to {hi:g} % overall (abstract, Sec. 8).",
           f"{BEHIND} the van does not follow the whole trace at either axle, but both fall behind by the same "
           f"distance (within {CLOSEST_DISTANCE_TOL_M:g} m): the energies compare.",
           f"{NOT_COMPARABLE}: one axle drives less of the cycle than the other; its energy is that of a shorter "
           "drive."]
    internal = "; ".join(f"{r['label']} " + ", ".join(f"{m} {r[m]['saving_internal_wh']:+.1f} Wh" for m in
                                                      result["models"]) for r in result["rows"])
    out.append(f"The same savings counted on the cells' energy (terminals + the pack's internal loss): {internal}.")
    return out


def format_markdown(result: dict[str, Any], command: str = "twin answer --markdown") -> str:
    """The table as Markdown (docs/ANSWER.md and the README's "The answer")."""
    head, rows = table_rows(result)
    lines = [f"**{result['question']}**", "",
             "| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    lines.append("")
    lines += [f"- {n}" for n in notes(result)]
    lines += ["", f"Generated by `{command}` from the shipped parameters; do not edit by hand."]
    return "\n".join(lines) + "\n"


def format_text(result: dict[str, Any]) -> str:
    """The table as plain text for the terminal."""
    head, rows = table_rows(result)
    widths = [max(len(h), *(len(r[k]) for r in rows)) for k, h in enumerate(head)]
    lines = [result["question"], "  ".join(h.ljust(w) for h, w in zip(head, widths)).rstrip()]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    lines += notes(result)
    return "\n".join(lines)


def format_html(result: dict[str, Any]) -> str:
    """The table as an HTML fragment (the report's first section)."""
    import html

    head, rows = table_rows(result)
    th = "".join(f"<th>{html.escape(h)}</th>" for h in head)
    trs = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in rows)
    return (f'<h2 id="answer">The answer</h2><p><strong>{html.escape(result["question"])}</strong></p>'
            f"<table><thead><tr>{th}</tr></thead><tbody>{trs}</tbody></table>"
            + "".join(f"<p>{html.escape(n)}</p>" for n in notes(result)))
