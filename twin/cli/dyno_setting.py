"""`twin dyno-setting --target F0,F1,F2`: the dyno's set coefficients for a target road load, by GTR 15's
iterative method on the twin's dyno scene (`twin.lab.dyno_setting`)."""

from __future__ import annotations

import argparse
from typing import Any

from twin.cli.common import add_vehicle_options, examples, finite_number, int_at_least, write_file_output
from twin.errors import ResultRefused, TwinInputError


def _triple(d: dict[str, float]) -> str:
    return f"f0 {d['f0_n']:.2f} N, f1 {d['f1_n_per_mps']:.4g} N/(m/s), f2 {d['f2_n_per_mps2']:.5g} N/(m/s)^2"


def iteration_table(result: dict[str, Any]) -> str:
    """The iterations as a text table: setting, the coast's coefficients, the worst error and where."""
    head = (f"{'it':>3} {'coast':<10} {'set f0':>9} {'f1':>9} {'f2':>10}   {'coast f0':>9} {'f1':>9} {'f2':>10}"
            f"   {'worst [N]':>9} {'at km/h':>7}")
    units = (f"{'':14} {'[N]':>9} {'[N/(m/s)]':>9} {'[N/(m/s)2]':>10}   {'[N]':>9} {'[N/(m/s)]':>9} "
             f"{'[N/(m/s)2]':>10}")
    lines = [head, units]
    for r in result["iterations"]:
        s, c = r["set"], r["coast"]
        mark = "" if r["iteration"] == 0 else ("  ok" if r["within_tolerance"] else "")
        lines.append(f"{r['iteration']:3d} {r['source']:<10} {s['f0_n']:9.2f} {s['f1_n_per_mps']:9.4f} "
                     f"{s['f2_n_per_mps2']:10.5f}   {c['f0_n']:9.2f} {c['f1_n_per_mps']:9.4f} {c['f2_n_per_mps2']:10.5f}"
                     f"   {r['worst_error_n']:+9.2f} {r['worst_speed_kmh']:7.0f}{mark}")
    return "\n".join(lines)


def cmd_dyno_setting(args: argparse.Namespace) -> int:
    """Check every input (nothing is created on a bad one), claim --out, run the procedure, report it."""
    from twin.cli.common import check_scene, load_params_for
    from twin.lab.dyno_setting import check_inputs, dyno_setting, read_coefficients, setting_yaml_text
    from twin.io import claim_output, to_json
    from twin.physics.road_load import RoadLoadCoefficients

    if args.coast_from <= args.coast_to:  # before the files are read (the library checks it too)
        raise TwinInputError(f"--from ({args.coast_from:g} km/h) must be above --to ({args.coast_to:g} km/h)")
    if (args.measured is None) != (args.measured_set is None):
        raise TwinInputError("--measured and --measured-set go together: a measured coast-down on the dyno and the "
                             "setting the dyno had during it")
    if args.mass is not None and args.measured is None:
        raise TwinInputError("--mass is the measured coast-down's equivalent mass: it needs --measured")
    scene = check_scene(args.scene)
    measured_fit = measured_set = None
    if args.measured is not None:
        from twin.cli.coastdown import fit_measured
        from twin.lab.coastdown import BAND_HALF_WIDTH_KPH

        runs, params, measured_fit = fit_measured(args.measured, args, BAND_HALF_WIDTH_KPH)
        measured_set, set_source = read_coefficients(args.measured_set, "--measured-set", params,
                                                     kmh_units=args.units == "kmh", setting=True)
        loss_source = f"measured: {', '.join(r.source for r in runs)} at {set_source}"
    else:
        params = load_params_for(args, str(scene))
        loss_source = f"the twin's dyno scene {scene.name}, coasting at GTR 15's start setting"
    target, target_source = read_coefficients(args.target, "--target", params, kmh_units=args.units == "kmh")
    check_inputs(params, target, scene, measured_set, args.coast_from, args.coast_to)
    out = claim_output(args.out, flag="--out", folder=False, force=args.force) if args.out is not None else None
    result = dyno_setting(params, target, scene, measured_fit=measured_fit, measured_set=measured_set,
                          tolerance_n=args.tolerance, max_iterations=args.max_iterations,
                          v0_kph=args.coast_from, v1_kph=args.coast_to)
    result.update(target_source=target_source, vehicle_loss_source=loss_source)
    last = result["iterations"][-1]
    speeds = list(last["errors_n"])
    if args.json:
        print(to_json(result))
    else:
        print(f"target ({target_source}): {_triple(result['target'])}")
        print(f"van's own losses on the rollers, as the coast-down fit sees them ({loss_source}): {_triple(result['vehicle_loss'])}")
        if "wheel_drag" in result:
            print(f"  the scene loses {_triple(result['scene_loss'])}; the rest is a drag on the driven wheels")
        print(f"tolerance {result['tolerance_n']:g} N at every reference speed ({speeds[0]}..{speeds[-1]} km/h); "
              f"coasts {args.coast_from:g} -> {args.coast_to:g} km/h in neutral on {scene.name}, "
              f"m_eq {result['coast']['m_eq_kg']:.1f} kg")
        print(iteration_table(result))
    if not result["converged"]:
        raise ResultRefused(
            f"dyno setting did not converge in {result['n_corrections']} correction(s): worst |F_s - F_t| "
            f"{abs(last['worst_error_n']):.2f} N at {last['worst_speed_kmh']:g} km/h, tolerance {args.tolerance:g} N "
            "(raise --max-iterations, or check the losses; nothing written)")
    text = setting_yaml_text(result, target_source, loss_source)
    if not args.json:
        s = RoadLoadCoefficients(*(result["set"][k] for k in ("f0_n", "f1_n_per_mps", "f2_n_per_mps2"))).as_kph()
        print(f"converged after {result['n_corrections']} correction(s): set the dyno to {_triple(result['set'])} "
              f"(= {s[0]:.2f} N, {s[1]:.5g} N/(km/h), {s[2]:.5g} N/(km/h)^2)")
        print(text, end="")
    write_file_output(args, out, text, "setting")
    return 0


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add the `dyno-setting` command."""
    from twin.lab.coastdown import TOLERANCE_N
    from twin.lab.dyno_setting import COAST_FROM_KPH, COAST_TO_KPH, MAX_ITERATIONS

    p = subparsers.add_parser(
        "dyno-setting", help="dyno set coefficients for a target road load (GTR 15 Annex 4 §8.1, SAE J2264)",
        description="The dyno operator's road-load setting: set = target - the van's own losses on the rollers, "
                    "then coast the twin's van down on its dyno scene (forward MuJoCo model, neutral), fit the "
                    "coast by GTR 15's speed bands and correct the setting by the error, until the coast is within "
                    "the tolerance of the target at every reference speed. The losses come from a measured "
                    "coast-down on the dyno (--measured, --measured-set) or, without one, from the scene itself "
                    "(a first coast at GTR 15's start setting 0.5 f0, 0.2 f1, f2).",
        epilog=examples("twin dyno-setting --target 180,1.5,0.5 --out dyno_set.yaml",
                        "twin dyno-setting --target road_load.yaml --measured models/van/examples/coastdown_dyno.csv "
                        "\\\n--measured-set models/van/params.yaml --out dyno_set_measured.yaml",
                        note="road_load.yaml: from twin coastdown ... --out road_load.yaml"))
    p.add_argument("--target", required=True, metavar="F0,F1,F2|YAML",
                   help="target road load: three numbers in N, N/(m/s), N/(m/s)^2 (the parameter file's units, v in "
                        "m/s; --units kmh for N, N/(km/h), N/(km/h)^2), or a YAML file: a road_load block (e.g. "
                        "from `twin coastdown --out`) or a whole parameter file")
    p.add_argument("--units", choices=("si", "kmh"), default="si",
                   help="units of the numbers in --target and --measured-set: si (v in m/s, default) or kmh "
                        "(WLTP tables); files are always SI")
    p.add_argument("--measured", nargs="+", metavar="MEASURED",
                   help="measured coast-down(s) of the van on the dyno (CSV, as `twin coastdown` reads): the van's "
                        "losses are its fit minus --measured-set")
    p.add_argument("--measured-set", metavar="F0,F1,F2|YAML",
                   help="the setting the dyno had during --measured (numbers, or a road_load / dyno_set block or a "
                        "parameter file; a negative first number needs the = form: --measured-set=-5,1,0.4)")
    p.add_argument("--mass", type=finite_number("--mass", positive=True), metavar="KG",
                   help="equivalent mass of the measured coast (default: the van's in neutral)")
    p.add_argument("--scene", default="dyno", help="dyno scene, by name or path (default dyno)")
    p.add_argument("--tolerance", type=finite_number("--tolerance", positive=True), default=TOLERANCE_N,
                   metavar="N", help=f"largest error at a reference speed, N (default {TOLERANCE_N:g}, GTR 15 §8.1)")
    p.add_argument("--max-iterations", type=int_at_least(1, "--max-iterations", 50), default=MAX_ITERATIONS,
                   metavar="K", help=f"corrections before giving up (exit 3; default {MAX_ITERATIONS})")
    p.add_argument("--from", dest="coast_from", type=finite_number("--from", positive=True), default=COAST_FROM_KPH,
                   metavar="KMH", help=f"simulated coasts start here (default {COAST_FROM_KPH:g} km/h)")
    p.add_argument("--to", dest="coast_to", type=finite_number("--to", positive=True), default=COAST_TO_KPH,
                   metavar="KMH", help=f"... and end here (default {COAST_TO_KPH:g} km/h)")
    p.add_argument("--out", metavar="FILE", help="write the setting as a dyno_set block (parameter-file form)")
    p.add_argument("--force", action="store_true", help="overwrite --out")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_vehicle_options(p)
    p.set_defaults(func=cmd_dyno_setting)
    return p
