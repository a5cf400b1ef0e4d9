"""Command line: `twin run | check | cycles ...` (thin handlers; the work is in the library).

Every expected user error (bad file, bad value, unknown name) is printed as one line on stderr with
exit code 2, never as a traceback.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from twin import __version__
from twin.errors import SimulationError, TwinInputError


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2)."""

    def error(self, message: str) -> None:  # noqa: D102
        raise TwinInputError(f"{self.prog}: {message}")


def _common(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("vehicle parameters")
    g.add_argument("--params", metavar="YAML", help="parameter file (default: models/van/params.yaml next to the "
                   "scene, else in the checkout)")
    g.add_argument("--set", dest="overrides", metavar="KEY=VALUE", action="append", default=[],
                   help="override one parameter by its dotted key, e.g. --set vehicle.mass_kg=1500 (repeatable)")
    g.add_argument("--fr", "--final-ratio", dest="fr", metavar="RATIO", type=_number("--fr"),
                   help="final-drive ratio (shorthand for --set driveline.final_drive_ratio=RATIO)")


def _number(flag: str):  # noqa: ANN202
    def parse(text: str) -> float:
        try:
            return float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} expects a number, got {text!r}") from None
    return parse


def load_params_for(args: argparse.Namespace, scene: str | None = None):  # noqa: ANN201
    """Parameters from --params (or the default next to the scene), with --set and --fr applied."""
    from twin.config import load_vehicle

    path = args.params
    if path is None and scene is not None:
        cand = Path(scene).resolve().parent.parent / "models" / "van" / "params.yaml"
        if cand.is_file():
            path = cand
    overrides = list(args.overrides)
    if args.fr is not None:
        overrides.append(f"driveline.final_drive_ratio={args.fr!r}")
    return load_vehicle(path, overrides)


def _check_scene(scene: str) -> Path:
    p = Path(scene)
    if not p.is_file():
        raise TwinInputError(f"scene file '{scene}' does not exist")
    return p


# ----------------------------------------------------------------------------------------------- run


def cmd_run(args: argparse.Namespace) -> int:
    """Simulate one cycle; print the summary; optionally write the results folder."""
    from twin import api
    from twin.cycles import load_cycle
    from twin.io import prepare_out_dir, to_json

    from twin import cli_render

    scene = _check_scene(args.scene)
    params = load_params_for(args, args.scene)
    cycle = load_cycle(args.cycle)
    out = prepare_out_dir(args.out) if args.out else None
    cli_render.check_video_args(args, scene)  # before any simulation: bad video options write nothing
    results = api.run(scene, cycle, params, model=args.model, gear_strategy=args.gears, progress=args.progress)
    summaries = [r.summary for r in results]
    if args.json:
        obj = summaries[0] if len(summaries) == 1 else {"models": summaries,
                                                        "difference": api.difference(summaries[0], summaries[1])}
        print(to_json(obj))
    else:
        from twin.report import format_summaries

        print(format_summaries(summaries, difference=len(summaries) == 2))
        for s in summaries:
            for w in s.get("warnings", []):
                print(f"warning ({s['model']}): {w}", file=sys.stderr)
    if out is not None:
        api.write_results(out, results, params)
        if not args.json:
            print(f"results written to {out}/")
    if getattr(args, "video", None):
        fwd = next(r for r in results if r.summary["model"] == "forward")
        cli_render.render_run_result(args, fwd, params, scene)
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    """Both models on one cycle with the attribution of their difference."""
    from twin.cycles import load_cycle
    from twin.io import prepare_out_dir, to_json
    from twin.studies import compare

    scene = _check_scene(args.scene)
    params = load_params_for(args, args.scene)
    cycle = load_cycle(args.cycle)
    out = None
    if args.out:
        out = prepare_out_dir(args.out)
        existing = [n for n in ("compare.json", "compare.csv", "compare.png") if (out / n).exists()]
        if existing and not args.force:
            raise TwinInputError(f"output file '{out / existing[0]}' exists (pass --force to overwrite)")
    res = compare.run_compare(params, cycle, scene, args.gears)
    if args.json:
        print(to_json({k: v for k, v in res.items() if k != "series"}))
    else:
        print(compare.format_text(res))
    if out is not None:
        compare.write_outputs(res, out)
        if not args.json:
            print(f"results written to {out}/")
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    """Print derived figures and the data conflicts of a parameter set."""
    from twin.checks import conflicts, derived_figures
    from twin.io import to_json

    params = load_params_for(args)
    fig = derived_figures(params)
    notes = conflicts(params, fig)
    if args.json:
        print(to_json({"figures": fig, "conflicts": notes}))
        return 0
    rl = fig["road_load"]
    print(f"{params.name}: final ratio {params.driveline.final_drive_ratio:g}, mass {params.vehicle.mass_kg:g} kg")
    print(f"road load F = f0 + f1 v + f2 v^2: f0 = {rl['f0_n']:.2f} N, f1 = {rl['f1_n_per_mps']:.4f} N/(m/s), "
          f"f2 = {rl['f2_n_per_mps2']:.4f} N/(m/s)^2  (= {rl['f2_n_per_kph2']:.5f} N/(km/h)^2)")
    print(f"power-to-mass ratio {fig['power_to_mass_w_per_kg']:.2f} W/kg -> WLTC class {fig['wltc_class_by_pmr']}")
    print(f"motor: base speed {fig['base_speed_rpm']:.0f} rpm, max speed {fig['max_speed_rpm']:.0f} rpm")
    print(f"power for the stated {fig['stated_top_speed_kmh']:.0f} km/h: {fig['wheel_power_for_stated_top_speed_kw']:.2f} kW "
          f"at the wheels, {fig['motor_power_for_stated_top_speed_kw']:.2f} kW at the motor "
          f"(peak {params.motor.peak_power_w / 1000:.2f} kW)")
    print("gear  ratio    mass factor  top speed loaded [km/h]  unloaded [km/h]  max wheel force [N]")
    for g in fig["gears"]:
        print(f"{g['gear']:>4}  {g['overall_ratio']:7.3f}  {g['mass_factor']:11.4f}  {g['top_speed_loaded_kmh']:23.1f}"
              f"  {g['top_speed_unloaded_kmh']:15.1f}  {g['max_wheel_force_n']:19.0f}")
    bm = fig["battery_model"]
    print(f"battery (Tremblay): E0 = {bm['e0_v']:.3f} V, K = {bm['k_v_per_ah']:.3e} V/Ah, A = {bm['a_v']:.3f} V, "
          f"B = {bm['b_per_ah']:.5f} 1/Ah")
    for n in notes:
        print(f"conflict: {n}")
    return 0


def cmd_cycles(args: argparse.Namespace) -> int:
    """List the built-in cycles."""
    from twin.cycles import list_cycles
    from twin.io import to_json

    rows = list_cycles()
    if args.json:
        print(to_json(rows))
        return 0
    print(f"{'name':<8} {'duration [s]':>12} {'distance [km]':>13} {'max [km/h]':>10} {'mean [km/h]':>11}  phases")
    for r in rows:
        alias = f" (alias {', '.join(r['aliases'])})" if r.get("aliases") else ""
        print(f"{r['name']:<8} {r['duration_s']:>12.0f} {r['distance_km']:>13.3f} {r['max_speed_kmh']:>10.1f} "
              f"{r['mean_speed_kmh']:>11.1f}  {', '.join(r['phases'])}{alias}")
    return 0


# ----------------------------------------------------------------------------------------------- parser


def build_parser() -> argparse.ArgumentParser:
    """The `twin` argument parser."""
    parser = _Parser(prog="twin", description="Digital twin of the GMTA-E1 electric van on a chassis dynamometer.")
    parser.add_argument("--version", action="version", version=f"twin {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("run", help="simulate a driving cycle and report energy, SOC, losses",
                       description="Simulate the van on a driving cycle.",
                       epilog="examples: twin run scenes/dyno.xml --cycle nedc --fr 4.3\n"
                              "          twin run scenes/dyno.xml --cycle wltc3b --fr 3.54 --model both --out runs/w3",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scene", help="MJCF scene (scenes/dyno.xml or scenes/road.xml)")
    p.add_argument("--cycle", required=True, help="nedc, wltc1, wltc2, wltc3a, wltc3b (= wltc3) or a CSV path")
    p.add_argument("--model", choices=["forward", "backward", "both"], default="forward",
                   help="forward: MuJoCo with a PI driver (default); backward: quasi-static, vectorised; "
                        "both: side by side with their differences")
    p.add_argument("--progress", action="store_true", help="progress bar for the forward run (stderr)")
    p.add_argument("--gears", metavar="STRATEGY", default=None,
                   help="gear strategy: auto, nedc, schedule, optimal or fixed:N (default: the parameter file's)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--out", metavar="DIR", help="write timeseries.csv, summary.json, params.yaml, plots and "
                   "(forward) trajectory.npz here")
    from twin import cli_render

    cli_render.add_video_args(p)
    _common(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("compare", help="forward vs backward on one cycle, with the causes of their difference",
                       description="Run both models on one cycle; split the battery-energy difference into "
                                   "driver deviation, integration step, shift transients, brake blending and "
                                   "rotating inertia (rows add up to the total).",
                       epilog="example: twin compare --cycle wltc3b --fr 3.54 --out runs/cmp")
    p.add_argument("--cycle", required=True, help="cycle name or CSV path")
    p.add_argument("--scene", default="scenes/dyno.xml", help="MJCF scene (default scenes/dyno.xml)")
    p.add_argument("--gears", metavar="STRATEGY", default=None, help="gear strategy (default: the parameter file's)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--out", metavar="DIR", help="write compare.json, compare.csv, compare.png here")
    p.add_argument("--force", action="store_true", help="overwrite existing output files")
    _common(p)
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("check", help="derived figures and data conflicts of the parameter set",
                       epilog="example: twin check --fr 3.54")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    _common(p)
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("cycles", help="list the built-in driving cycles")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_cycles)

    from twin import cli_studies

    cli_studies.register(sub, _common)
    cli_render.register(sub, _common)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code (0 ok, 2 bad input, 3 simulation failure)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if not getattr(args, "func", None):
            parser.print_help()
            return 2
        return int(args.func(args) or 0)
    except TwinInputError as exc:
        print(f"twin: error: {exc}", file=sys.stderr)
        return 2
    except SimulationError as exc:
        print(f"twin: simulation failed: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print("twin: interrupted", file=sys.stderr)
        return 130


def _entry() -> Any:  # pragma: no cover - console script shim
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
