"""`twin report`: one self-contained HTML page that redoes the study's figures with this twin.

Figures 7, 8, 10, 11, 12, 13, 14 (model part), 15 of the study (shared/reference/paper.md), each with
the twin's numbers beside the numbers the study states, and a plain list of where the twin differs
and why. Plots are embedded as base64 PNG, so the file stands alone. The page opens with the answer
(`twin.studies.answer`: both models); the studies are computed with the backward model from the
parameter set given (by default the shipped GMTA-E1 data), the grade study also with the forward
model on its first profiles. Every energy is net at the pack terminals unless named otherwise.
"""

from __future__ import annotations

import base64
import dataclasses
import html
import io
from collections.abc import Sequence
from typing import Any

import numpy as np

from twin import __version__
from twin.backward import run_backward
from twin.config import StudyFigures, VehicleParams, load_study_figures
from twin.cycles import load_cycle
from twin.gears import resolve_strategy
from twin.studies import answer, grades, lab_cycles, range_test, steady, sweep, topspeed
from twin.studies.maps import saving_pct
from twin.units import J_TO_WH

CYCLES = ("nedc", "wltc2", "wltc3b")
CYCLE_LABEL = {"nedc": "NEDC", "wltc2": "WLTC-2", "wltc3b": "WLTC-3 (3b)"}
SHORT_LABEL = {"nedc": "NEDC", "wltc2": "WLTC-2", "wltc3b": "WLTC-3"}
FIGURE_IDS = ("fig7", "fig8", "fig10", "fig11", "fig12", "fig13", "fig14", "fig15")


def study_ratios(params: VehicleParams) -> tuple[float, float]:
    """The study's two axles (original, new): `final_ratios` of the parameter set's study figures."""
    r_old, r_new = load_study_figures(params).final_ratios
    return float(r_old), float(r_new)


def _png_b64(fig: Any) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _img(fig_id: str, fig: Any, alt: str) -> str:
    return (f'<figure><img id="{fig_id}" alt="{html.escape(alt)}" src="data:image/png;base64,{_png_b64(fig)}">'
            f"<figcaption>{html.escape(alt)}</figcaption></figure>")


def _table(head: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    def cell(x: Any) -> str:
        if x is None:
            return "&ndash;"
        if isinstance(x, float):
            return f"{x:.2f}"
        return html.escape(str(x))

    th = "".join(f"<th>{html.escape(h)}</th>" for h in head)
    trs = "".join("<tr>" + "".join(f"<td>{cell(c)}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{th}</tr></thead><tbody>{trs}</tbody></table>"


def cycle_pairs(params: VehicleParams, gear_strategy: str | None = None) -> dict[str, Any]:
    """Per cycle and ratio: SOC at the end, terminal energy, and the energy over the seconds both ratios follow."""
    ratios = study_ratios(params)
    out = {}
    for name in CYCLES:
        cyc = load_cycle(name)
        strategy = resolve_strategy(params, cyc, gear_strategy)  # parsed once per cycle
        runs = {fr: run_backward(params.with_final_ratio(fr), cyc, strategy) for fr in ratios}
        both = np.ones(len(cyc) - 1, dtype=bool)
        for r in runs.values():
            both &= ~np.asarray(r.series["infeasible"], dtype=bool)
        dt = runs[ratios[0]].series["dt_s"]
        per = {}
        for fr, r in runs.items():
            s = r.summary
            per[f"{fr:g}"] = {
                "soc_end_pct": 100.0 * s["soc_end"], "energy_terminal_wh": s["energy_battery_terminal_net_wh"],
                "energy_cells_wh": s["energy_battery_net_wh"], "consumption_wh_per_km": s["consumption_wh_per_km"],
                "infeasible_s": s["trace"]["infeasible_s"], "overspeed_s": s["backward"]["trace"]["overspeed_s"],
                "energy_both_follow_wh": float((r.series["battery_terminal_power_w"][both] * dt[both]).sum()) * J_TO_WH,
            }
        a, b = per[f"{ratios[0]:g}"], per[f"{ratios[1]:g}"]
        out[name] = {"ratios": per, "distance_km": cyc.distance_m / 1000.0, "both_follow_s": float(dt[both].sum()),
                     "duration_s": cyc.duration_s,
                     "saving_wh": a["energy_terminal_wh"] - b["energy_terminal_wh"],
                     "saving_pct": saving_pct(a["energy_terminal_wh"], b["energy_terminal_wh"]),
                     "saving_both_follow_wh": a["energy_both_follow_wh"] - b["energy_both_follow_wh"],
                     "saving_both_follow_pct": saving_pct(a["energy_both_follow_wh"], b["energy_both_follow_wh"])}
    return out


def _pairs_figure(pairs: dict[str, Any], key: str, ylabel: str, title: str, paper: dict[str, float] | None = None):  # noqa: ANN202
    from twin.plots import label
    from twin.studies import new_figure

    fig, (ax,) = new_figure(width_in=7.5, height_in=3.8)
    ratios = [float(k) for k in pairs[CYCLES[0]]["ratios"]]  # the two axles cycle_pairs ran
    x = np.arange(len(CYCLES))
    w = 0.38
    for k, fr in enumerate(ratios):
        vals = [pairs[c]["ratios"][f"{fr:g}"][key] for c in CYCLES]
        bars = ax.bar(x + (k - 0.5) * w, vals, w * 0.95, color=f"C{k}", label=f"twin, final ratio {fr:g}")
        ax.bar_label(bars, fmt="%.1f", fontsize=7)
    if paper:
        px = [i for i, c in enumerate(CYCLES) if c in paper]
        ax.plot(x[px] - 0.5 * w, [paper[CYCLES[i]] for i in px], "k*", ms=10, label="study, Sec. 5.2")
    ax.set_xticks(x, [CYCLE_LABEL[c] for c in CYCLES])
    ax.set_ylabel(label(*ylabel.split("|")))
    ax.set_title(title)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8, loc="lower right")
    if key == "soc_end_pct":
        lo = min(min(pairs[c]["ratios"][f"{fr:g}"][key] for fr in ratios for c in CYCLES),
                 min(paper.values()) if paper else 100.0)
        ax.set_ylim(lo - 2.0, 100.5)
    return fig


def _cmp(x: float, y: float, tol: float = 0.005) -> str:
    """'above', 'below' or 'at' (x against y, relative tolerance)."""
    if abs(x - y) <= tol * max(abs(y), 1e-12):
        return "at"
    return "above" if x > y else "below"


def _span(values: Any, fmt: str) -> str:
    """'lo to hi' of some figures, each formatted with `fmt`."""
    v = sorted(values)
    return f"{v[0]:{fmt}} % to {v[-1]:{fmt}} %"


def _differences(pairs: dict[str, Any], sw: dict[str, Any], top: dict[str, Any], st: dict[str, Any],
                 gr: dict[str, Any], params: VehicleParams) -> list[str]:
    """Plain statements of where the twin differs from the study, with the reason (worded from the numbers)."""
    paper = load_study_figures(params)
    ratios = r_old, r_new = study_ratios(params)
    k_old, k_new = f"{r_old:g}", f"{r_new:g}"
    out = []
    peak_kw = params.motor.peak_power_w / 1000.0
    top_l = {b["fr"]: b for b in top["max"]}
    t43, t354 = top_l[r_old], top_l[r_new]
    behind = {c: [pairs[c]["ratios"][f"{fr:g}"]["infeasible_s"] for fr in ratios] for c in CYCLES}
    any_behind = any(v > 0 for vs in behind.values() for v in vs)
    none_feasible = [c for c in CYCLES if sw["cycles"][c]["optimum_fr"] is None]
    if none_feasible:
        out.append(
            f"The twin's van cannot follow {', '.join(CYCLE_LABEL[c] for c in none_feasible)} completely at any final "
            f"ratio of the sweep (Fig. 7: no feasible point there, so no optimum). With the study's data (peak motor "
            f"power {peak_kw:.2f} kW, road load of Table 1) the van tops out at {t43['top_speed_loaded_kmh']:.1f} km/h "
            f"against the road load, below the NEDC's 120 km/h and the WLTC-3 Extra-High phase (131 km/h); with the "
            f"{k_old} axle the motor also reaches its speed limit at {t43['top_speed_unloaded_kmh']:.1f} km/h in 5th. "
            f"The WLTCs also ask for accelerations beyond the motor's power (by its power-to-mass ratio the van is a "
            f"WLTC class 1 vehicle).")
    if any_behind:
        out.append("Seconds behind the trace on one cycle: " + "; ".join(
            f"{CYCLE_LABEL[c]} {behind[c][0]:.0f} s at {k_old}, {behind[c][1]:.0f} s at {k_new}" for c in CYCLES)
            + ". Where the van cannot follow, the backward model drives it at full power until it is back on the "
              "trace (as R83 asks of a dyno driver), so both axles drive nearly the same distance and their energies "
              "compare; the forward MuJoCo model does the same with its PI driver (`twin compare` measures how far "
              "apart the two models are on each cycle, and why).")
    whole = "; ".join(f"{CYCLE_LABEL[c]} {pairs[c]['saving_wh']:+.0f} Wh ({pairs[c]['saving_pct']:+.1f} %)"
                      for c in CYCLES)
    contrary = [c for c in CYCLES if pairs[c]["saving_wh"] < 0]
    out.append(
        f"Whole cycles, energy of {k_old} minus {k_new} at the terminals: {whole}; the study measured savings of "
        f"{paper.saving_wh['nedc']:g} Wh (NEDC) to {paper.saving_wh['wltc3b']:g} Wh (WLTC-3) with {k_new}."
        + (f" The twin has the sign the other way round on {', '.join(CYCLE_LABEL[c] for c in contrary)}: there "
           f"the {k_old} axle skips more of the fast part of the trace (motor speed limit), and the energy it does not "
           f"spend there outweighs its lower efficiency." if contrary else ""))
    out.append(
        "Like for like, over the seconds that both axles follow: " + "; ".join(
            f"{CYCLE_LABEL[c]} {pairs[c]['saving_both_follow_wh']:+.1f} Wh "
            f"({pairs[c]['saving_both_follow_pct']:+.2f} %, "
            f"over {pairs[c]['both_follow_s']:.0f} of {pairs[c]['duration_s']:.0f} s)" for c in CYCLES)
        + f" saved by {k_new}, against the study's +{paper.saving_pct['nedc']:g} % (NEDC) to "
          f"+{paper.saving_pct['wltc3b']:g} % (WLTC-3). The twin's motor loss map is "
          "chosen (models/van), not measured; how much a shorter axle gains depends on it.")
    soc = {c: pairs[c]["ratios"][k_old]["soc_end_pct"] for c in CYCLES}
    ps = paper.soc_end_pct
    out.append(
        f"State of charge after one cycle from full, {k_old} axle (Fig. 10): " + "; ".join(
            f"{CYCLE_LABEL[c]} {soc[c]:.2f} % ({_cmp(soc[c], ps[c], 5e-4)} the study's {ps[c]:g} %)" for c in CYCLES)
        + f". The study has WLTC-2 {_cmp(ps['wltc2'], ps['nedc'], 5e-4)} NEDC; the twin has it "
          f"{_cmp(soc['wltc2'], soc['nedc'], 5e-4)} (WLTC-2 covers {pairs['wltc2']['distance_km']:.1f} km against "
          f"the NEDC's "
          f"{pairs['nedc']['distance_km']:.1f} km).")
    e_nedc = paper.saving_wh["nedc"] / (paper.saving_pct["nedc"] / 100.0)
    e_w3 = paper.saving_wh["wltc3b"] / (paper.saving_pct["wltc3b"] / 100.0)
    kwh = params.battery.rated_energy_kwh
    out.append(
        f"The study's own numbers do not fit together: its savings and percentages (Sec. 7.4) imply measured cycle "
        f"energies of about {e_nedc:.0f} Wh (NEDC) and {e_w3:.0f} Wh (WLTC-3) with the {k_new} axle (saving / "
        f"percentage), i.e. about {e_nedc / pairs['nedc']['distance_km']:.0f} and "
        f"{e_w3 / pairs['wltc3b']['distance_km']:.0f} Wh/km, while its SOC figures (Sec. 5.2) mean "
        f"{(100 - ps['nedc']) / 100 * kwh * 1000:.0f} Wh and {(100 - ps['wltc3b']) / 100 * kwh * 1000:.0f} Wh of a "
        f"{kwh:g} kWh pack. The twin uses {pairs['nedc']['ratios'][k_old]['energy_terminal_wh']:.0f} Wh on NEDC "
        f"({k_old}). The model-against-test discrepancies of Fig. 14 "
        f"({_span([d for by in paper.model_vs_test_pct.values() for d in by.values()], '+.2f')}) cannot be redone "
        "without the measured energies, which the study gives only as a plot.")
    v43, v354 = paper.top_speed_kph_by_final_ratio[r_old], paper.top_speed_kph_by_final_ratio[r_new]
    out.append(
        f"Top speed (Fig. 8): with the dyno unloaded the twin gives {t43['top_speed_unloaded_kmh']:.1f} km/h at {k_old} "
        f"(study: {v43:.0f} km/h; the motor speed limit was chosen to match it) and {t354['top_speed_unloaded_kmh']:.1f} "
        f"km/h at {k_new} (study: {v354:.0f} km/h): the twin scales with the ratio ({v43:.0f} x {k_old} / {k_new} = "
        f"{v43 * r_old / r_new:.1f} km/h), the measurement did not quite. Against the road load the twin tops out at "
        f"{t43['top_speed_loaded_kmh']:.1f} km/h ({k_old}) and {t354['top_speed_loaded_kmh']:.1f} km/h ({k_new}), limited "
        "by power.")
    eff_ok = [p for p in st["points"] if p["status"] == "ok"]
    lo = [p["efficiency"] for p in eff_ok if p["speed_kmh"] < 60]
    hi = [p["efficiency"] for p in eff_ok if p["speed_kmh"] >= 80]
    e110 = [p["efficiency"] for p in eff_ok if p["speed_kmh"] == 110]
    if lo and hi:
        out.append(
            f"Efficiency at constant speed (Fig. 15): the twin gives {100 * min(lo):.0f}-{100 * max(lo):.0f} % below "
            f"60 km/h and {100 * min(hi):.0f}-{100 * max(hi):.0f} % from 80 km/h"
            + (f" ({100 * max(e110):.0f} % at 110 km/h)" if e110 else "")
            + f"; the study reports {efficiency_text(paper)}."
            + (" The twin is far more efficient at low speed: its loss map has no large fixed load, while the "
               "study's meter saw everything the van draws (controller, auxiliaries), which dominates at low power."
               if min(lo) > 0.30 else ""))
    sv = gr["savings"][0] if gr["savings"] else None
    if sv:
        out.append(
            f"Road grades (Fig. 11-12): on {gr['profiles']} profiles drawn as in the study the twin gives a mean "
            f"saving "
            f"of {sv['saving_wh']['mean']:+.0f} Wh ({sv['saving_pct']['mean']:+.1f} %) for {k_new} against {k_old} (the "
            f"study: lower energy with {k_new}); {gr['per_ratio'][0]['runs_infeasible']} of {gr['profiles']} runs at {k_old} "
            f"and {gr['per_ratio'][1]['runs_infeasible']} at {k_new} fall behind the trace somewhere, so the remark on "
            "whole-cycle comparisons applies here too. The study's grades are a fresh random slope every second "
            f"(mean {gr['profiles_stats']['mean_grade_pct']:.1f} %, net climb about "
            f"{gr['profiles_stats']['net_climb_m']['mean']:.0f} m over the cycle): `twin grades --generator smooth` "
            "draws a road that could exist.")
    return out


def _inline(text: str) -> str:
    """Plain text as HTML: escaped, with `code` spans (as the CLI prints them) set as <code>."""
    parts = html.escape(text).split("`")
    return "".join(f"<code>{x}</code>" if k % 2 else x for k, x in enumerate(parts))


def efficiency_text(paper: StudyFigures) -> str:
    """The study's efficiency statements (Sec. 7.5, Fig. 15) in words, from its figures."""
    (v_lo, e_lo), = paper.efficiency_at_most_pct_below_kph.items()
    (v_hi, e_hi), = paper.efficiency_at_least_pct_above_kph.items()
    (v_pk, e_pk), = paper.efficiency_peak_pct_at_kph.items()
    return (f"above {e_hi:g} % beyond {v_hi:g} km/h, at most {e_lo:g} % below {v_lo:g} km/h, {e_pk:g} % maximum "
            f"at {v_pk:g} km/h")


def _study_cycle_energies(paper: StudyFigures) -> str:
    """The study's cycle-energy figures (Sec. 7.4) in words."""
    r_old, r_new = paper.final_ratios
    k_old, k_new = f"{r_old:g}", f"{r_new:g}"
    w, pct, mvt = paper.saving_wh, paper.saving_pct, paper.model_vs_test_pct
    lo, hi = paper.saving_range_pct

    def between(fr: float) -> str:
        ranked = sorted(mvt[fr].items(), key=lambda kv: kv[1])
        (c_lo, d_lo), (c_hi, d_hi) = ranked[0], ranked[-1]
        return f"between {d_lo:+.2f} % ({SHORT_LABEL[c_lo]}) and {d_hi:+.2f} % ({SHORT_LABEL[c_hi]})"

    return (f"savings from {w['nedc']:g} Wh (NEDC) to {w['wltc3b']:g} Wh (WLTC-3), +{pct['nedc']:g} % and "
            f"+{pct['wltc3b']:g} %; model against test with {k_old} {between(r_old)}, with {k_new} {between(r_new)}; "
            f"{lo:g} % to {hi:g} % saving overall")


def _figures_json(paper: StudyFigures) -> dict[str, Any]:
    """The study's figures as JSON-ready values (mapping keys as text)."""
    def plain(v: Any) -> Any:
        if isinstance(v, dict):
            return {f"{k:g}" if isinstance(k, float) else str(k): plain(x) for k, x in v.items()}
        return list(v) if isinstance(v, tuple) else v

    return {f.name: plain(getattr(paper, f.name)) for f in dataclasses.fields(paper)}


def _leaves(node: Any, prefix: str = "") -> dict[str, Any]:
    """Dotted key -> value of every leaf of a nested parameter mapping."""
    if not isinstance(node, dict):
        return {prefix: node}
    out: dict[str, Any] = {}
    for k, v in node.items():
        out.update(_leaves(v, f"{prefix}.{k}" if prefix else str(k)))
    return out


def changed_keys(params: VehicleParams, other: VehicleParams) -> dict[str, tuple[Any, Any]]:
    """The parameters `other` sets differently from `params` (dotted key -> (params', other's)); the road
    load as its coefficients, derived or given; the files they name left out."""
    from twin.config import to_dict
    from twin.physics.road_load import road_load_coefficients

    a, b = _leaves(to_dict(params)), _leaves(to_dict(other))
    for d, p in ((a, params), (b, other)):
        rl = road_load_coefficients(p)
        for k in ("f0_n", "f1_n_per_mps", "f2_n_per_mps2"):
            d[f"road_load.{k}"] = float(getattr(rl, k))
    skip = {"motor.map_file", "stated.figures_file", "base_dir", "name"}
    return {k: (a.get(k), b[k]) for k in b if k not in skip and a.get(k) != b[k]}


def fitted_header(path: Any, what: str) -> list[str]:
    """The `#   WHAT: ...` lines of a fitted parameter file's header (`command`, `warning`), as text."""
    from pathlib import Path

    out = []
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        if not line.startswith("#"):
            break
        if line.startswith(f"#   {what}: "):
            out.append(line.split(": ", 1)[1])
    return out


def fitted_by(path: Any) -> str | None:
    """The command a fitted parameter file was made by (its `#   command:` header line), if it says."""
    return next(iter(fitted_header(path, "command")), None)


def study_fit(params: VehicleParams, gear_strategy: str | None = None) -> dict[str, Any]:
    """The study-fit van (models/van/study_fit.yaml) beside `params` on the study's targets
    (models/van/study_targets.yaml), and the savings it predicts per cycle."""
    from twin.lab import targets as tg
    from twin.config import load_vehicle
    from twin.resources import study_fit_path, study_targets_path

    path = study_fit_path()
    fit = load_vehicle(path)
    ts = tg.load_targets(study_targets_path(), params)
    rows_p, rows_f = tg.table(ts, params), tg.table(ts, fit)
    return {"file": str(path), "command": fitted_by(path), "warnings": fitted_header(path, "warning"),
            "changed": changed_keys(params, fit),
            "targets": [{**f, "model_params": p["model_after"], "residual_params": p["residual_sigma"],
                         "met_params": p["met"]} for p, f in zip(rows_p, rows_f)],
            "met_fit": tg.met_summary(rows_f), "met_params": tg.met_summary(rows_p),
            "cycles": cycle_pairs(fit, gear_strategy)}


def study_fit_text(sf: dict[str, Any], pairs: dict[str, Any], paper: StudyFigures) -> list[str]:
    """The study-fit section's paragraphs, worded from its numbers."""
    r_old, r_new = paper.final_ratios
    k_old, k_new = f"{r_old:g}", f"{r_new:g}"
    changed = "; ".join(f"{k} {a:.4g} -> {b:.4g}" if isinstance(a, float) and isinstance(b, float) else
                        f"{k} {a} -> {b}" for k, (a, b) in sf["changed"].items())
    missed = sorted((r for r in sf["targets"] if r["met"] == "no"), key=lambda r: -abs(r["residual_sigma"]))
    out = [f"The study-fit van (models/van/study_fit.yaml) is this van "
           f"with {changed}"
           + (f", fitted by `{sf['command']}`" if sf["command"] else "") + ". It is an alternative to the "
           "Table 1 van, never a replacement: the physically bounded set that comes closest to the study's figures"
           + (" (the fit's warnings: " + "; ".join(sf["warnings"]) + ")" if sf["warnings"] else "") + ".",
           f"On the {len(sf['targets'])} targets (models/van/study_targets.yaml, each with its sigma and source) the "
           f"study-fit van {sf['met_fit'].replace('met: ', 'meets ')}; this report's van "
           f"{sf['met_params'].replace('met: ', 'meets ')}."]
    if missed:
        out.append("Beyond 2 sigma the study-fit van cannot meet: " + "; ".join(
            f"{r['target']} (study {r['value']}, fit {r['model_after']:.2f}, {r['residual_sigma']:+.1f} sigma)"
            for r in missed) + ".")
    fc = sf["cycles"]
    out.append(f"Saving of {k_new} against {k_old} the study-fit van predicts (whole cycles, at the terminals): " + "; ".join(
        f"{CYCLE_LABEL[c]} {fc[c]['saving_wh']:+.1f} Wh ({fc[c]['saving_pct']:+.2f} %)" for c in CYCLES)
        + " (over the seconds both axles follow: " + "; ".join(
        f"{CYCLE_LABEL[c]} {fc[c]['saving_both_follow_wh']:+.1f} Wh ({fc[c]['saving_both_follow_pct']:+.2f} %)"
        for c in CYCLES) + ")"
        + "; this report's van: " + "; ".join(
        f"{CYCLE_LABEL[c]} {pairs[c]['saving_wh']:+.1f} Wh ({pairs[c]['saving_pct']:+.2f} %)" for c in CYCLES)
        + f"; the study measured {paper.saving_wh['nedc']:g} Wh (+{paper.saving_pct['nedc']:g} %) on NEDC and "
          f"{paper.saving_wh['wltc3b']:g} Wh (+{paper.saving_pct['wltc3b']:g} %) on WLTC-3.")
    return out


def _study_fit_html(sf: dict[str, Any], pairs: dict[str, Any], paper: StudyFigures) -> str:
    def r(x: float | None) -> str:
        return f"{x:+.2f}" if x is not None else "&ndash;"

    head = ["target", "study", "sigma", "source", "this van", "r [sigma]", "study fit", "r [sigma]", "met (fit)"]
    rows = [[t["target"], t["value"], t["sigma"], t["source"], t["model_params"], r(t["residual_params"]),
             t["model_after"], r(t["residual_sigma"]), t["met"]] for t in sf["targets"]]
    fc = sf["cycles"]
    k_old, k_new = (f"{x:g}" for x in paper.final_ratios)
    cyc = [[CYCLE_LABEL[c], fc[c]["ratios"][k_old]["energy_terminal_wh"], fc[c]["ratios"][k_new]["energy_terminal_wh"],
            fc[c]["saving_wh"], fc[c]["saving_pct"], fc[c]["saving_both_follow_wh"], fc[c]["saving_both_follow_pct"],
            pairs[c]["saving_wh"], pairs[c]["saving_pct"],
            (f"{paper.saving_wh[c]} Wh, +{paper.saving_pct[c]} %" if c in paper.saving_wh else None)] for c in CYCLES]
    return ("<h2>The study's figures as targets: the study-fit van</h2>"
            + "".join(f"<p>{_inline(x)}</p>" for x in study_fit_text(sf, pairs, paper))
            + _table(head, rows)
            + _table(["cycle", f"fit {k_old} [Wh]", f"fit {k_new} [Wh]", "fit saving [Wh]", "[%]",
                      "fit, seconds both follow [Wh]", "[%]", "this van's saving [Wh]", "[%]", "study (test)"], cyc)
            + "<p>Residual r = (model &minus; study) / sigma, 0 on the allowed side of a bound; met: within 1 or 2 "
              "sigma, or no. <code>twin calibrate --targets models/van/study_targets.yaml --params "
              "models/van/study_fit.yaml</code> prints the table.</p>")


def map_band(params_by_map: dict[str, VehicleParams], gear_strategy: str | None = None) -> dict[str, Any]:
    """The saving of 3.54 over 4.3 on the answer's cycles (`answer.CYCLES`: NEDC, WLTC-1, WLTC-2, WLTC-3b) for
    each motor map, and its band across the measured maps (`twin.studies.maps.band`), from the backward model."""
    from twin.components import motor_loss_map

    first = next(iter(params_by_map.values()))
    res = sweep.run_sweep_maps(params_by_map, [load_cycle(c) for c in answer.CYCLES], study_ratios(first),
                               gear_strategy=gear_strategy)
    return {**res["band"], "max_speed_rad_s": first.motor.max_speed_rad_s,
            "grid_top_speed_rad_s": {n: float(motor_loss_map(p).speed_rad_s[-1]) for n, p in params_by_map.items()}}


def _band_html(b: dict[str, Any]) -> str:
    from twin.studies import maps

    head, rows = maps.band_rows(b, answer.CYCLE_LABEL)
    short = {n: v for n, v in b["grid_top_speed_rad_s"].items() if v < b["max_speed_rad_s"]}
    files = ", ".join(f"<code>{html.escape(n)}</code>" for n in b["measured"])
    return ("<h2>The study's answer as a band over measured motor maps</h2>"
            f"<p>The study gives no loss map for its motor, and the sign of the answer depends on the map's shape. "
            f"The saving of 3.54 over 4.3 ({html.escape(b['basis'])}) with each shipped map: the twin's "
            f"<code>{maps.LOSS_MODEL}</code> map and the measured induction motor/inverter maps {files}, each scaled "
            "to the van by one rule (peak torque and peak power onto the van's; "
            "<code>models/van/maps/README.md</code>). Backward model, Table 1 van otherwise.</p><ul>"
            + "".join(f"<li>{_inline(x)}</li>" for x in maps.band_text(b, answer.CYCLE_LABEL)) + "</ul>"
            + _table(head, rows)
            + (f"<p>Maps whose grid ends below the van's maximum motor speed ({b['max_speed_rad_s']:g} rad/s), "
               "where the twin holds the loss of the top row: " + ", ".join(
                   f"<code>{html.escape(n)}</code> ({v:.0f} rad/s)" for n, v in short.items())
               + "; their figures at high motor speed (the 4.3 axle in 5th gear) rest on that extrapolation.</p>"
               if short else "")
            + "<p>Of the measured maps only MC_AC83 is a lab test (Virginia Tech, 1997); MC_AC25 and MC_AC30 are "
              "the makers' published data. None is the study's motor.</p>"
            + "<p><code>twin sweep --maps all --fr 4.3,3.54 --cycle nedc,wltc1,wltc2,wltc3b</code> prints the "
              "same table (add <code>--model forward</code> for the forward model).</p>")


FORWARD_PROFILES = 8
"""Grade profiles the forward model drives in the report (the first of the backward model's set, same seed)."""


def _grades_both(gr: dict[str, Any], gr_b: dict[str, Any] | None, gr_f: dict[str, Any] | None) -> str:
    """The grade study's saving by both models, side by side (the forward one on the first profiles)."""
    def row(what: str, g: dict[str, Any]) -> list[Any]:
        sv = g["savings"][0]
        return [what, g["profiles"], sv["saving_wh"]["mean"], sv["saving_pct"]["mean"], sv["saving_wh"]["std"],
                f"{sv['pairs_saving']}/{sv['pairs']}",
                f"{g['per_ratio'][0]['runs_infeasible']} / {g['per_ratio'][1]['runs_infeasible']}"]

    rows = [row("backward, every profile", gr)]
    rows += [row(f"backward, the first {g['profiles']}", g) for g in (gr_b,) if g is not None]
    rows += [row(f"forward, the first {g['profiles']}", g) for g in (gr_f,) if g is not None]
    return ("<p>Saving of 3.54 against 4.3 on the same grade profiles, both models (net energy at the pack "
            "terminals):</p>"
            + _table(["model, profiles", "profiles", "mean saving [Wh]", "mean saving [%]", "std [Wh]",
                      "pairs where 3.54 saves", "runs behind the trace, 4.3 / 3.54"], rows))


def build_report(params: VehicleParams, profiles: int | None = None, seed: int = grades.SEED,
                 gear_strategy: str | None = None, sweep_ratios: Sequence[float] | None = None,
                 maps: dict[str, VehicleParams] | None = None,
                 forward_profiles: int = FORWARD_PROFILES) -> tuple[str, dict[str, Any]]:
    """Run every study and lay out the page; with `maps` (one parameter set per motor map,
    `twin.studies.maps.params_per_map`) also the saving of 3.54 over 4.3 as a band across them.

    The page opens with the answer (`twin.studies.answer`, both models); the grade study shows the
    forward model's saving on the first `forward_profiles` profiles beside the backward model's
    (0: backward only).

    Returns:
        (HTML text, the numbers shown, as a JSON-friendly dict).
    """
    ratios = r_old, r_new = study_ratios(params)
    k_old, k_new = f"{r_old:g}", f"{r_new:g}"
    frs = list(sweep_ratios) if sweep_ratios is not None else [round(3.0 + 0.05 * k, 12) for k in range(41)]
    sw = sweep.run_sweep(params, [load_cycle(c) for c in CYCLES], frs, gear_strategy=gear_strategy)
    top = topspeed.run_topspeed(params, ratios)
    pairs = cycle_pairs(params, gear_strategy)
    w3 = load_cycle("wltc3b")
    gr = grades.run_grades(params, w3, ratios, profiles, seed, "paper", gear_strategy=gear_strategy,
                           keep_profiles=True)
    st = steady.run_steady(params, tuple(load_study_figures(params).gears_by_speed_kph), ratios)  # the study's speeds
    rng = range_test.run_ranges(params, w3, ratios, gear_strategy=gear_strategy)
    diffs = _differences(pairs, sw, top, st, gr, params)
    paper = load_study_figures(params)
    ans = answer.run_answer(params)
    n_fwd = min(int(forward_profiles), gr["profiles"])
    gr_b = gr_f = None
    if n_fwd > 0:
        gr_b = grades.run_grades(params, w3, ratios, n_fwd, seed, "paper", gear_strategy=gear_strategy)
        gr_f = grades.run_grades(params, w3, ratios, n_fwd, seed, "paper", model="forward", gear_strategy=gear_strategy)

    parts: list[str] = []
    add = parts.append
    add(answer.format_html(ans))
    add("<h2>Where the twin differs from the study, and why</h2><ul>"
        + "".join(f"<li>{_inline(d)}</li>" for d in diffs) + "</ul>")

    # Fig. 7
    add("<h2>Fig. 7 &mdash; consumption against the final ratio</h2>")
    add(_img("fig7", sweep.figure(sw), "Fig. 7: consumption at the pack terminals against final ratio; hollow "
             "markers: the van falls behind the trace as at every ratio nearby; crosses: not comparable"))
    add("<p>The study (Sec. 5.2): except for WLTC-2, lower final ratios give lower consumption.</p>")
    add(_table(["cycle", "optimum", "on the grid's edge", "closest ratio", "seconds behind there", "note"],
               [[CYCLE_LABEL[c], sw["cycles"][c]["optimum_fr"],
                 "yes: the best ratio may lie beyond" if sw["cycles"][c].get("optimum_on_edge") else "no",
                 sw["cycles"][c].get("closest_fr"), sw["cycles"][c].get("closest_infeasible_s"),
                 sw["cycles"][c]["note"]] for c in CYCLES]))
    add(_table(["cycle", "final ratio", "at the terminals [Wh/km]", "internal (cells) [Wh/km]", "internal loss [Wh]",
                "cannot follow [s]", ""],
               [[CYCLE_LABEL[c], p["fr"], p["consumption_wh_per_km"], p["consumption_internal_wh_per_km"],
                 p["energy_battery_internal_loss_wh"], p["infeasible_s"],
                 "; ".join(([f"optimum{', at the grid edge' if sw['cycles'][c].get('optimum_on_edge') else ''}"]
                            if p["fr"] == sw["cycles"][c]["optimum_fr"] else [])
                           + (["the study's axle"] if p["study_ratio"] else [])
                           + ([sweep.NOT_COMPARABLE] if not p["comparable"] else []))]
                for c in CYCLES for p in sw["cycles"][c]["points"]
                if p["study_ratio"] or p["fr"] == sw["cycles"][c]["optimum_fr"] or not p["comparable"]]))

    # Fig. 8
    add("<h2>Fig. 8 &mdash; top speed per gear, and gradability</h2>")
    add(_img("fig8", topspeed.figure(top), f"Fig. 8: top speed per gear for final ratios {k_old} and {k_new} (road load and "
             "dyno unloaded); gradability against speed, eq. 8"))
    add(_table(["final ratio", "twin, road load [km/h]", "twin, unloaded [km/h]", "study (Sec. 6) [km/h]"],
               [[b["fr"], b["top_speed_loaded_kmh"], b["top_speed_unloaded_kmh"], b["paper_kmh"]] for b in top["max"]]))
    add(_table(["final ratio", "gear", "road load [km/h]", "unloaded [km/h]", "max gradability [%]", "limited by"],
               [[g["fr"], g["gear"], g["top_speed_loaded_kmh"], g["top_speed_unloaded_kmh"], g["max_grade_pct"],
                 g["limited_by"]] for g in top["gears"]]))

    # Fig. 10
    add("<h2>Fig. 10 &mdash; state of charge at the end of each cycle</h2>")
    add(_img("fig10", _pairs_figure(pairs, "soc_end_pct", "SOC at the end|%", "SOC after one cycle from full charge",
                                     paper.soc_end_pct), "Fig. 10: SOC at the end of NEDC, WLTC-2 and WLTC-3, "
             f"final ratios {k_old} and {k_new}"))
    add(_table(["cycle", f"twin {k_old} [%]", f"twin {k_new} [%]", "study (Sec. 5.2) [%]"],
               [[CYCLE_LABEL[c], pairs[c]["ratios"][k_old]["soc_end_pct"], pairs[c]["ratios"][k_new]["soc_end_pct"],
                 paper.soc_end_pct.get(c)] for c in CYCLES]))
    soc = paper.soc_end_pct
    add(f"<p>The study: SOC = {soc['nedc']:g} % (NEDC), {soc['wltc2']:g} % (WLTC-2) and {soc['wltc3b']:g} % (WLTC-3, "
        f"{paper.wltc3_distance_km:g} km, {paper.wltc3_max_speed_kph:g} km/h) from a full "
        f"battery; higher with {k_new} on every cycle (Fig. 10).</p>")

    # Fig. 11, 12
    add("<h2>Fig. 11 and 12 &mdash; random road grades on WLTC-3</h2>")
    add(_img("fig11", grades.profile_figure(w3, gr["profiles_grade"], gr.get("limit_rad"), "paper"),
             "Fig. 11: one grade profile drawn as in the study (uniform between 0 and psi_max of eq. 8)"))
    add(_img("fig12", grades.figure(gr), f"Fig. 12: net energy at the pack terminals over {gr['profiles']} grade "
             f"profiles, final ratios {k_old} and {k_new}"))
    add(_table(["final ratio", "terminals, mean [Wh]", "std [Wh]", "min [Wh]", "max [Wh]", "mean [Wh/km]",
                "runs behind trace"],
               [[r["fr"], r["energy_battery_terminal_net_wh"]["mean"], r["energy_battery_terminal_net_wh"]["std"],
                 r["energy_battery_terminal_net_wh"]["min"], r["energy_battery_terminal_net_wh"]["max"],
                 r["consumption_wh_per_km"]["mean"], f"{r['runs_infeasible']}/{gr['profiles']}"]
                for r in gr["per_ratio"]]))
    n_grade = paper.grade_profiles_per_ratio
    add(_grades_both(gr, gr_b, gr_f))
    add(f"<p>The study (Sec. 7.2): {2 * n_grade} runs, {n_grade} per ratio; lower energy with the 3.5 ratio than "
        f"with {k_old}.</p>")

    # Fig. 13, 15
    add("<h2>Fig. 13 &mdash; energy in one minute at constant speed</h2>")
    add(_img("fig13", steady.figure(st, ("energy",)), "Fig. 13: battery energy in 60 s at constant speed, every "
             "gear that holds it"))
    add("<p>The study (Sec. 7.3): similar at low speeds, lower with 3.5 at high speeds. Gears it drove: "
        + html.escape("; ".join(f"{k} km/h in {', '.join(map(str, v))}" for k, v in
                                st["paper_gears_by_speed_kmh"].items())) + ".</p>")
    add("<h2>Fig. 14 &mdash; energy per cycle (model part)</h2>")
    add(_img("fig14", _pairs_figure(pairs, "energy_terminal_wh", "Battery energy (terminals)|Wh",
                                     "Energy per cycle, twin (backward model)"),
             f"Fig. 14 (model part): battery energy per cycle, final ratios {k_old} and {k_new}"))
    add(_table(["cycle", f"twin {k_old} [Wh]", f"twin {k_new} [Wh]", "saving [Wh]", "saving [%]",
                "saving, seconds both follow [Wh]", "[%]", "study saving (test)"],
               [[CYCLE_LABEL[c], pairs[c]["ratios"][k_old]["energy_terminal_wh"],
                 pairs[c]["ratios"][k_new]["energy_terminal_wh"], pairs[c]["saving_wh"], pairs[c]["saving_pct"],
                 pairs[c]["saving_both_follow_wh"], pairs[c]["saving_both_follow_pct"],
                 (f"{paper.saving_wh[c]} Wh, +{paper.saving_pct[c]} %" if c in paper.saving_wh else None)]
                for c in CYCLES]))
    add(f"<p>The study (Sec. 7.4): {_study_cycle_energies(paper)}.</p>")
    add("<h2>Fig. 15 &mdash; powertrain efficiency at constant speed</h2>")
    add(_img("fig15", steady.figure(st, ("efficiency",)), "Fig. 15: wheel energy / battery energy at constant speed"))
    add(f"<p>The study (Sec. 7.5): {html.escape(efficiency_text(paper))}.</p>")
    best = [b for b in st["best"] if b["gear"] is not None]
    add(_table(["final ratio", "speed [km/h]", "best gear", "energy [Wh]", "efficiency [%]", "gears that hold it"],
               [[b["fr"], b["speed_kmh"], b["gear"], b["energy_battery_wh"], 100 * b["efficiency"],
                 ", ".join(map(str, b["holding_gears"]))] for b in best]))

    # range
    add("<h2>Range, SAE J1634 single-cycle spirit (not in the study)</h2>")
    add(_table(["final ratio", "range [km]", "repetitions", "usable energy [kWh]", "consumption [Wh/km]", "ended by"],
               [[r["fr"], r["range_km"], r["repetitions_completed"], r["usable_energy_wh"] / 1000.0,
                 r["consumption_wh_per_km"], r["end_reason"]] for r in rng["results"]]))

    band = map_band(maps, gear_strategy) if maps else None
    if band is not None:
        add(_band_html(band))

    sf = study_fit(params, gear_strategy)
    add(_study_fit_html(sf, pairs, paper))

    lab = lab_cycles.run_lab_cycles(params)
    add("<h2>The cycles a test lab would drive (UN GTR 15 Annex 1; not in the study)</h2>")
    veh = lab["vehicle"]
    add(f"<p>Power-to-mass ratio {veh['pmr_w_per_kg']:.2f} W/kg (class {veh['class_by_pmr']} by PMR, "
        f"{html.escape(veh['pmr_paragraph'])}); v_max {veh['v_max_kmh']:.1f} km/h; as an electric vehicle the van "
        f"is assigned class {html.escape(veh['class_assigned'])} "
        f"({html.escape(veh['class_assigned_paragraph'])}). The study drove the WLTCs as published; a lab drives "
        f"the assigned one, downscaled and capped as Annex 1 prescribes "
        f"(<code>twin cycles --vehicle</code>, <code>--cycle wltc</code>).</p>")
    add(_table(["trace", "cycle", "max [km/h]", "distance [km]", "cannot follow, backward [s]",
                "cannot follow, forward [s]", "outside ±2 km/h, forward [s]", "IWR [%]", "RMSSE [km/h]",
                "GTR 15 drive quality"],
               [[r["label"], r["cycle"], r["max_speed_kmh"], r["distance_km"], r["backward_infeasible_s"],
                 r["forward_infeasible_s"], r["forward_time_outside_band_s"], r["IWR_pct"], r["RMSSE_kmh"],
                 "pass" if r["drive_quality_pass"] and r["forward_trace_valid"] else "fail"] for r in lab["rows"]]))
    add(f"<p>{html.escape(lab_cycles.why_text(lab))}</p>")

    title = f"{params.name}: the study's figures redone with the twin"
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>
body {{ font-family: sans-serif; max-width: 1100px; margin: 2em auto; color: #222; line-height: 1.4; }}
img {{ max-width: 100%; }} figure {{ margin: 1em 0; }} figcaption {{ font-size: 0.9em; color: #555; }}
table {{ border-collapse: collapse; margin: 0.8em 0; font-size: 0.9em; }}
th, td {{ border: 1px solid #bbb; padding: 3px 8px; text-align: right; }} th {{ background: #eee; }}
li {{ margin: 0.4em 0; }}
</style></head><body>
<h1>{html.escape(title)}</h1>
<p>twin {html.escape(__version__)}, backward (quasi-static) model, the forward (MuJoCo) model beside it in the
answer, the grade study and the lab cycles; study: <em>Influence of the Final Ratio on the
Consumption of an Electric Vehicle under Conditions of Standardized Driving Cycles</em>. Mass
{params.vehicle.mass_kg:g} kg, peak motor power {params.motor.peak_power_w / 1000:.2f} kW; every energy and
consumption is net at the pack terminals (what a meter reads); the cells' energy and the pack's internal loss are
named as such where shown.</p>
{''.join(parts)}
</body></html>
"""
    numbers = {"sweep": {c: {k: v for k, v in sw["cycles"][c].items() if k != "points"} for c in CYCLES},
               "topspeed": top["max"], "cycles": pairs,
               "grades": {"per_ratio": gr["per_ratio"], "savings": gr["savings"],
                          "first_profiles": {m: {"profiles": g["profiles"], "savings": g["savings"]}
                                             for m, g in (("backward", gr_b), ("forward", gr_f)) if g is not None}},
               "answer": ans,
               "steady_best": st["best"],
               "range": [{k: v for k, v in r.items() if k != "repetitions"} for r in rng["results"]],
               "differences": diffs, "paper": _figures_json(paper),
               "study_fit": {"file": sf["file"], "command": sf["command"], "warnings": sf["warnings"],
                             "changed": {k: list(v) for k, v in sf["changed"].items()}, "targets": sf["targets"],
                             "met_fit": sf["met_fit"], "met_params": sf["met_params"],
                             "savings": {c: {k: sf["cycles"][c][k] for k in ("saving_wh", "saving_pct",
                                                                             "saving_both_follow_wh",
                                                                             "saving_both_follow_pct")}
                                         for c in CYCLES}},
               "map_band": band,
               "figures": list(FIGURE_IDS),
               "lab_cycles": {"assigned": lab["assigned"], "rows": lab["rows"], "why": lab_cycles.why_text(lab)}}
    return page, numbers


def write_report(path: str, page: str) -> None:
    """Write the page atomically."""
    from twin.io import write_text

    write_text(path, page)
