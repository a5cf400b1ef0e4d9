"""The study commands: `twin answer | sweep | grades | steady | topspeed | range | report`.

Handlers are thin: check every input and every output path first (so bad input writes nothing), run
the study (`twin.studies.*`), print a table or one JSON object, write the files. The studies take a
list of final ratios, so their --fr replaces the single-ratio --fr of the vehicle options. Every
expected error is a `TwinInputError`: one line on stderr, exit code 2.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

from twin.cli.common import (add_vehicle_options, examples, check_outputs, emit, finite_number, int_at_least,
                             load_params_for, write_file_output)
from twin.cli import cycles as cli_cycles
from twin.errors import TwinInputError
from twin.limits import MAX_PROFILES, MAX_REPETITIONS, MAX_SPEED_KMH, MAX_SPEEDS

DEFAULT_SWEEP_FR = "3.0:5.0:0.05"
STUDY_AXLES_TEXT = "the study's two axles, final_ratios in study_figures.yaml"
DEFAULT_SPEEDS = "20,40,60,80,90,100,110"


# ----------------------------------------------------------------------------------------------- argument types


def parse_speeds_kmh(text: str) -> list[float]:
    """Comma list of speeds in km/h, each > 0.

    Raises:
        TwinInputError: empty list, a non-number, a speed <= 0.
    """
    items = [s.strip() for s in str(text).split(",")]
    if not any(items) or any(not s for s in items):
        raise TwinInputError(f"--speeds expects a comma list of speeds in km/h, got {text!r}")
    if len(items) > MAX_SPEEDS:
        raise TwinInputError(f"--speeds: {len(items)} speeds, more than the limit of {MAX_SPEEDS}")
    out = []
    for s in items:
        try:
            v = float(s)
        except ValueError:
            raise TwinInputError(f"--speeds: {s!r} is not a number") from None
        if not (0.0 < v <= MAX_SPEED_KMH):
            raise TwinInputError(f"--speeds: speeds must be > 0 km/h and at most {MAX_SPEED_KMH:g} km/h, got {s}")
        out.append(v)
    return out


def _cycles(text: str, params: Any = None, args: Any = None) -> list:  # noqa: ANN202 - list[Cycle]
    from twin.lab.wltc import resolve_cycle

    names = [s.strip() for s in str(text).split(",")]
    if not any(names) or any(not n for n in names):
        raise TwinInputError(f"--cycle expects a cycle name, a CSV path or a comma list of them, got {text!r}")
    cycles = [resolve_cycle(n, params, getattr(args, "downscale", None), getattr(args, "cap", None)) for n in names]
    seen = set()
    for c in cycles:
        if c.name in seen:
            raise TwinInputError(f"--cycle: cycle {c.name!r} is given twice")
        seen.add(c.name)
    return cycles


# ----------------------------------------------------------------------------------------------- shared steps


def _executor(args: argparse.Namespace, default: str, desc: str):  # noqa: ANN202 - an executor
    from twin.executor import make_executor

    return make_executor(getattr(args, "dask", None), getattr(args, "workers", None), default=default,
                         timeout_s=getattr(args, "dask_timeout", 10.0), desc=desc)


def _maps(args: argparse.Namespace, params: Any) -> dict | None:  # noqa: ANN401
    """--maps: one parameter set per named motor map, each map read and checked now; None without --maps."""
    if getattr(args, "maps", None) is None:
        return None
    from twin.studies import maps

    return maps.params_per_map(params, maps.parse_maps(args.maps))


MAPS_HELP = ("run over motor maps: 'all' or a comma list of loss-model, mc_ac25, mc_ac30, mc_ac83 (the shipped "
             "loss-model map and three measured induction maps scaled to the van, models/van/maps/README.md); with "
             "final ratios 4.3 and 3.54 the saving of 3.54 is given as a band across the measured maps")


def _model_and_scene(args: argparse.Namespace) -> None:
    from twin.studies import check_model

    check_model(args.model)


# ----------------------------------------------------------------------------------------------- handlers


def cmd_sweep(args: argparse.Namespace) -> int:
    """Consumption against the final ratio per cycle (Fig. 7) and the best ratio per cycle."""
    from twin.studies import parse_ratios
    from twin.studies import sweep as study

    params = load_params_for(args)
    frs = parse_ratios(args.fr_spec if args.fr_spec is not None else DEFAULT_SWEEP_FR)
    cycles = _cycles(args.cycle, params, args)
    _model_and_scene(args)
    by_map = _maps(args, params)
    out = check_outputs(args.out, study.OUTPUT_FILES, args.force)
    ex = _executor(args, "local", "sweep") if (args.model != "backward" or args.dask or args.workers) else None
    try:
        if by_map is not None:
            result = study.run_sweep_maps(by_map, cycles, frs, model=args.model, gear_strategy=args.gears,
                                          scene=args.scene, executor=ex)
        else:
            result = study.run_sweep(params, cycles, frs, model=args.model, gear_strategy=args.gears,
                                     scene=args.scene, executor=ex)
    finally:
        if ex is not None:
            ex.close()
    if by_map is not None:
        return emit(args, result, study.format_text_maps(result), out, lambda d: study.write_outputs_maps(d, result))
    return emit(args, result, study.format_text(result), out, lambda d: study.write_outputs(d, result))


def cmd_grades(args: argparse.Namespace) -> int:
    """The random road-grade study (Sec. 7.1-7.2, Fig. 11-12)."""
    from twin.studies import grades as study

    params = load_params_for(args)
    frs = _final_ratios(args, params)
    cycles = _cycles(args.cycle, params, args)
    if len(cycles) != 1:
        raise TwinInputError("--cycle: the grade study takes one cycle")
    cycle = cycles[0]
    if args.generator == "paper" and (args.net_climb_m is not None or args.rms_grade_pct is not None
                                      or args.corr_length_m is not None):
        raise TwinInputError("--net-climb-m, --rms-grade-pct and --corr-length-m apply to --generator smooth")
    _model_and_scene(args)
    out = check_outputs(args.out, study.OUTPUT_FILES, args.force)
    ex = _executor(args, "serial" if args.model == "backward" else "local", "grade runs")
    try:
        result = study.run_grades(
            params, cycle, frs, n_profiles=args.profiles, seed=args.seed, generator=args.generator, model=args.model,
            gear_strategy=args.gears, scene=args.scene, executor=ex,
            rms_grade=(args.rms_grade_pct / 100.0 if args.rms_grade_pct is not None else study.SMOOTH_RMS_GRADE),
            corr_length_m=args.corr_length_m if args.corr_length_m is not None else study.SMOOTH_CORR_LENGTH_M,
            net_climb=args.net_climb_m, keep_profiles=out is not None)
    finally:
        ex.close()
    public = {k: v for k, v in result.items() if k not in ("profiles_grade", "limit_rad")}
    return emit(args, public, study.format_text(result), out, lambda d: study.write_outputs(d, result, cycle))


def cmd_steady(args: argparse.Namespace) -> int:
    """Energy in one minute and efficiency at constant speed in every gear (Fig. 13, 15)."""
    from twin.studies import steady as study

    params = load_params_for(args)
    frs = _final_ratios(args, params)
    speeds = parse_speeds_kmh(args.speeds)
    _model_and_scene(args)
    out = check_outputs(args.out, study.OUTPUT_FILES, args.force)
    ex = _executor(args, "serial" if args.model == "backward" else "local", "steady runs")
    try:
        result = study.run_steady(params, speeds, frs, model=args.model, scene=args.scene, executor=ex)
    finally:
        ex.close()
    return emit(args, result, study.format_text(result), out, lambda d: study.write_outputs(d, result))


def cmd_topspeed(args: argparse.Namespace) -> int:
    """Top speed per gear (Fig. 8) and gradability against speed (eq. 8)."""
    from twin.studies import topspeed as study

    params = load_params_for(args)
    frs = _final_ratios(args, params)
    out = check_outputs(args.out, study.OUTPUT_FILES, args.force)
    result = study.run_topspeed(params, frs, model=args.model, scene=args.scene)
    return emit(args, result, study.format_text(result), out, lambda d: study.write_outputs(d, result))


def cmd_range(args: argparse.Namespace) -> int:
    """Range from full charge by repeating a cycle (SAE J1634 single-cycle spirit)."""
    from twin.studies import range_test as study

    params = load_params_for(args)
    frs = _final_ratios(args, params)
    if args.fr_spec is None:
        frs = frs[:1]  # the original axle
    cycles = _cycles(args.cycle, params, args)
    if len(cycles) != 1:
        raise TwinInputError("--cycle: the range test repeats one cycle")
    _model_and_scene(args)
    out = check_outputs(args.out, study.OUTPUT_FILES, args.force)
    result = study.run_ranges(params, cycles[0], frs, model=args.model, gear_strategy=args.gears, scene=args.scene,
                              max_repetitions=args.max_repetitions)
    return emit(args, result, study.format_text(result), out, lambda d: study.write_outputs(d, result))


def cmd_report(args: argparse.Namespace) -> int:
    """One self-contained HTML page with the study's figures redone by the twin."""
    from twin.io import claim_output, to_json
    from twin.studies import report as study

    params = load_params_for(args)
    if args.fr_spec is not None:
        from twin.config import load_study_figures

        old, new = load_study_figures(params).final_ratios
        raise TwinInputError(f"twin report compares the study's ratios {old:g} and {new:g}; --fr does not apply "
                             "(use --set for other parameters)")
    by_map = _maps(args, params) if args.maps != "none" else None
    target = claim_output(args.out, flag="--out", folder=False, force=args.force)
    path = target.path
    page, numbers = study.build_report(params, profiles=args.profiles, seed=args.seed, gear_strategy=args.gears,
                                       maps=by_map, forward_profiles=args.forward_profiles)
    study.write_report(str(path), page)
    target.commit()
    if args.json:
        print(to_json({"report": str(path), **numbers}))
    else:
        for d in numbers["differences"]:
            print(f"- {d}")
        print(f"report written to {path}")
    return 0


def cmd_answer(args: argparse.Namespace) -> int:
    """The study's question and the twin's answer: the saving of 3.54 over 4.3 per cycle, both models."""
    from twin.io import claim_output, to_json
    from twin.studies import answer as study

    params = load_params_for(args)
    if args.fr_spec is not None:
        raise TwinInputError("twin answer compares the study's ratios 4.3 and 3.54; --fr does not apply "
                             "(use --set for other parameters)")
    names = [c.name for c in _cycles(args.cycle, params, args)]
    models = ["backward", "forward"] if args.model == "both" else [args.model]
    for m in models:
        from twin.studies import check_model

        check_model(m)
    target = claim_output(args.out, flag="--out", folder=False, force=args.force) if args.out is not None else None
    ex = _executor(args, "local", "answer") if "forward" in models or args.dask or args.workers else None
    try:
        result = study.run_answer(params, names, models, scene=args.scene, executor=ex)
    finally:
        if ex is not None:
            ex.close()
    md = study.format_markdown(result)
    print(to_json(result) if args.json else md if args.markdown else study.format_text(result))
    if target is not None:
        write_file_output(args, target, md, "the answer (Markdown)")
    return 0


# ----------------------------------------------------------------------------------------------- parser


def _final_ratios(args: argparse.Namespace, params: Any) -> list[float]:
    """--fr, else the study's two axles (`final_ratios` of the parameter set's study figures)."""
    from twin.config import load_study_figures
    from twin.studies import parse_ratios

    if args.fr_spec is not None:
        return parse_ratios(args.fr_spec)
    return [float(x) for x in load_study_figures(params).final_ratios]


def _fr_option(p: argparse.ArgumentParser, default_text: str) -> None:
    p.add_argument("--fr", "--final-ratio", dest="fr_spec", metavar="RATIOS", default=None,
                   help=f"final ratios: START:STOP:STEP (stop included within step/2) or a comma list "
                        f"(default {default_text})")
    p.set_defaults(fr=None)


def _outputs(p: argparse.ArgumentParser, files: Sequence[str]) -> None:
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--out", metavar="DIR", help=f"write {', '.join(files)} here")
    p.add_argument("--force", action="store_true", help="replace an existing output folder")


def _model_opts(p: argparse.ArgumentParser, gears: bool = True) -> None:
    from twin.studies import DEFAULT_SCENE, MODELS

    p.add_argument("--model", choices=MODELS, default="backward",
                   help="backward (quasi-static, default) or forward (MuJoCo)")
    p.add_argument("--scene", default=DEFAULT_SCENE, help=f"MJCF scene of the forward model (default {DEFAULT_SCENE})")
    if gears:
        p.add_argument("--gears", metavar="STRATEGY", default=None,
                       help="gear strategy: auto, nedc, schedule, optimal or fixed:N (default: the parameter file's)")


def _executor_opts(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("scale-out")
    g.add_argument("--workers", type=int_at_least(1, "--workers"), metavar="N", default=None,
                   help="local process pool of N workers (default: the forward model uses every core, the backward "
                        "model runs in this process)")
    g.add_argument("--dask", metavar="ADDRESS", default=None, help="run on a Dask scheduler, e.g. tcp://host:8786 "
                   "(needs pip install '.[dask]')")
    g.add_argument("--dask-timeout", dest="dask_timeout", type=finite_number("--dask-timeout", positive=True), default=10.0,
                   metavar="S", help="give up connecting to the Dask scheduler after S seconds (default 10)")


def register(subparsers: Any) -> None:
    """Add the study commands to the `twin` sub-parsers (the object `add_subparsers` returns)."""
    from twin.studies import grades, range_test, steady, sweep, topspeed

    def add(name: str, help_text: str, epilog: str) -> argparse.ArgumentParser:
        p = subparsers.add_parser(name, help=help_text, description=help_text[0].upper() + help_text[1:] + ".",
                                  epilog=examples(epilog), conflict_handler="resolve")
        add_vehicle_options(p)
        return p

    p = add("answer", "the study's question answered: saving of 3.54 over 4.3 per cycle, both models",
            "twin answer --model backward")
    _fr_option(p, "4.3 and 3.54")
    p.add_argument("--cycle", default="nedc,wltc1,wltc2,wltc3b",
                   help="comma list of cycles (default nedc,wltc1,wltc2,wltc3b)")
    from twin.studies import DEFAULT_SCENE

    p.add_argument("--model", choices=("both", "backward", "forward"), default="both",
                   help="both (default), backward (quasi-static, a second) or forward (MuJoCo)")
    p.add_argument("--scene", default=DEFAULT_SCENE, help=f"MJCF scene of the forward model (default {DEFAULT_SCENE})")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--markdown", action="store_true", help="print the table as Markdown (docs/ANSWER.md)")
    p.add_argument("--out", metavar="FILE", help="also write the Markdown table to FILE")
    p.add_argument("--force", action="store_true", help="overwrite an existing FILE")
    _executor_opts(p)
    p.set_defaults(func=cmd_answer)

    p = add("sweep", "consumption against final ratio per cycle (Fig. 7) and the best ratio",
            "twin sweep --fr 3.0:5.0:0.05 --cycle nedc,wltc2,wltc3b --json")
    _fr_option(p, DEFAULT_SWEEP_FR)
    p.add_argument("--cycle", default="nedc,wltc2,wltc3b", help="comma list of cycles (default nedc,wltc2,wltc3b)")
    cli_cycles.add_cycle_options(p)
    p.add_argument("--maps", metavar="NAMES", default=None, help=MAPS_HELP + " (default: the parameter file's map)")
    _model_opts(p)
    _executor_opts(p)
    _outputs(p, sweep.OUTPUT_FILES)
    p.set_defaults(func=cmd_sweep)

    p = add("grades", "random road grades: energy at two final ratios (Sec. 7.1-7.2, Fig. 12)",
            "twin grades --profiles 80 --fr 4.3,3.54 --cycle wltc3b --seed 1")
    _fr_option(p, STUDY_AXLES_TEXT)
    p.add_argument("--cycle", default="wltc3b", help="the cycle (default wltc3b)")
    cli_cycles.add_cycle_options(p)
    p.add_argument("--profiles", type=int_at_least(1, "--profiles", MAX_PROFILES), default=None,
                   help=f"grade profiles (default: the study's, grade_profiles_per_ratio in study_figures.yaml; at "
                        f"most {MAX_PROFILES})")
    p.add_argument("--seed", type=int_at_least(0, "--seed"), default=grades.SEED,
                   help=f"seed of the profile set (default {grades.SEED})")
    p.add_argument("--generator", choices=grades.GENERATORS, default="paper",
                   help="paper: uniform in [0, psi_max of eq. 8] every second; smooth: distance-based random road")
    p.add_argument("--net-climb-m", dest="net_climb_m", type=finite_number("--net-climb-m"), default=None, metavar="H",
                   help="smooth: net height gained over the cycle (default 0)")
    p.add_argument("--rms-grade-pct", dest="rms_grade_pct", type=finite_number("--rms-grade-pct", positive=True),
                   default=None, metavar="PCT", help=f"smooth: RMS grade about the mean (default {100 * grades.SMOOTH_RMS_GRADE:g})")
    p.add_argument("--corr-length-m", dest="corr_length_m", type=finite_number("--corr-length-m", positive=True),
                   default=None, metavar="L", help=f"smooth: correlation length in distance (default {grades.SMOOTH_CORR_LENGTH_M:g})")
    _model_opts(p)
    _executor_opts(p)
    _outputs(p, grades.OUTPUT_FILES)
    p.set_defaults(func=cmd_grades)

    p = add("steady", "energy in one minute and efficiency at constant speed in every gear (Fig. 13, 15)",
            "twin steady --speeds 20,40,60,80,90,100,110 --fr 4.3,3.54")
    _fr_option(p, STUDY_AXLES_TEXT)
    p.add_argument("--speeds", default=DEFAULT_SPEEDS, metavar="KMH",
                   help=f"comma list of speeds in km/h (default {DEFAULT_SPEEDS})")
    _model_opts(p, gears=False)
    _executor_opts(p)
    _outputs(p, steady.OUTPUT_FILES)
    p.set_defaults(func=cmd_steady)

    p = add("topspeed", "top speed per gear, road load and dyno unloaded (Fig. 8), and gradability",
            "twin topspeed --fr 4.3,3.54")
    _fr_option(p, STUDY_AXLES_TEXT)
    _model_opts(p, gears=False)
    _outputs(p, topspeed.OUTPUT_FILES)
    p.set_defaults(func=cmd_topspeed)

    p = add("range", "range from full charge repeating a cycle (SAE J1634 single-cycle spirit)",
            "twin range --cycle wltc3b --fr 4.3")
    _fr_option(p, "the first of " + STUDY_AXLES_TEXT)
    p.add_argument("--cycle", default="wltc3b", help="the cycle to repeat (default wltc3b)")
    cli_cycles.add_cycle_options(p)
    p.add_argument("--max-repetitions", dest="max_repetitions",
                   type=int_at_least(1, "--max-repetitions", MAX_REPETITIONS),
                   default=500, help="stop after this many repetitions at the latest (default 500)")
    _model_opts(p)
    _outputs(p, range_test.OUTPUT_FILES)
    p.set_defaults(func=cmd_range)

    p = add("report", "one HTML page with the study's figures redone by the twin", "twin report --out report.html")
    _fr_option(p, STUDY_AXLES_TEXT)
    p.add_argument("--out", default="report.html", metavar="FILE", help="the HTML file (default report.html)")
    p.add_argument("--force", action="store_true", help="overwrite an existing file")
    p.add_argument("--json", action="store_true", help="print the numbers as one JSON object")
    p.add_argument("--profiles", type=int_at_least(1, "--profiles", MAX_PROFILES), default=None,
                   help="grade profiles for Fig. 12 (default: the study's, grade_profiles_per_ratio in "
                        "study_figures.yaml)")
    p.add_argument("--seed", type=int_at_least(0, "--seed"), default=grades.SEED, help="seed of the grade profiles")
    p.add_argument("--forward-profiles", dest="forward_profiles",
                   type=int_at_least(0, "--forward-profiles", MAX_PROFILES), default=8, metavar="N", help="grade profiles the forward model drives beside the backward one "
                   "(the first N of the set; default 8, 0 = backward only)")
    p.add_argument("--gears", metavar="STRATEGY", default=None, help="gear strategy (default: the parameter file's)")
    p.add_argument("--maps", metavar="NAMES", default="all",
                   help="motor maps of the band section (the saving of 3.54 over 4.3 on NEDC, WLTC-1, WLTC-2 and "
                        "WLTC-3b per map, lowest and highest over the measured ones): 'all' (default), a comma list of "
                        "loss-model, mc_ac25, mc_ac30, mc_ac83, or 'none' to leave the section out; the other "
                        "figures use the parameter file's map")
    p.set_defaults(func=cmd_report)
