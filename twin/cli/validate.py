"""`twin validate MEASURED [MEASURED ...]`: the twin on each measured driven speed trace, against the test."""

from __future__ import annotations

import argparse
from typing import Any

from twin.cli.common import add_vehicle_options, examples, finite_number
from twin.errors import TwinInputError


def params_for_run(args: argparse.Namespace, run: Any):  # noqa: ANN201 - VehicleParams
    """The run's parameters: --params, else the sidecar's file, else the default; then the sidecar's
    overrides (test mass, final ratio), then --set and --fr (the command line wins)."""
    import re

    from twin.config import load_vehicle

    path = args.params or run.params_path()
    command_line = list(args.overrides) + ([f"driveline.final_drive_ratio={args.fr!r}"] if args.fr is not None else [])
    try:
        return load_vehicle(path, run.overrides() + command_line)
    except TwinInputError as exc:
        if run.sidecar_path is None:
            raise
        try:  # is it the sidecar's (its parameter file or overrides)? Then say so, in the sidecar's words
            load_vehicle(args.params, command_line)
        except TwinInputError as cli:
            raise cli from None
        try:
            load_vehicle(path, run.overrides())
        except TwinInputError as own:
            exc = own
        raise TwinInputError(f"sidecar '{run.sidecar_path}': " + re.sub(r"^--set\b", "overrides", str(exc))) from None


def check_out_dir(out: str | None, force: bool):  # noqa: ANN201 - twin.io.OutputTarget | None
    """The output folder, claimed before any work (`twin.io.claim_output`, the rule of every output)."""
    from twin.cli.common import check_outputs

    return check_outputs(out, ("validation.json",), force)


def cmd_validate(args: argparse.Namespace) -> int:
    """Read and check every run (and its parameters) first, then run the model on each and compare."""
    from twin.lab import validation
    from twin.io import save_figure, to_json, write_text
    from twin.lab.measured import read_measured

    if args.smooth is not None and args.smooth < 0:
        raise TwinInputError(f"--smooth must be >= 0 s, got {args.smooth:g}")
    if args.lookahead < 0:
        raise TwinInputError(f"--lookahead must be >= 0 s, got {args.lookahead:g}")
    if args.model == "forward":
        from twin.cli.common import check_scene

        check_scene(args.scene)
    runs = [read_measured(m) for m in args.measured]
    names = [r.name for r in runs]
    if len(set(names)) != len(names):
        raise TwinInputError("two measured runs have the same file name; their outputs would collide")
    params = [params_for_run(args, r) for r in runs]
    if args.model == "forward":  # the whole scene, before any run: one the forward model cannot use is refused
        from twin.cli.common import check_scene

        check_scene(args.scene, params[0])
    out = check_out_dir(args.out, args.force)
    figs = [validation.validate_run(r, p, args.model, args.scene, args.smooth, args.step, args.gears,
                                    args.lookahead)
            for r, p in zip(runs, params)]
    public = {"model": args.model, "runs": [validation.public(f) for f in figs]}
    print(to_json(public) if args.json else validation.table_text(figs))
    if out is not None:
        import matplotlib.pyplot as plt

        target, out = out, out.tmp  # filled under a temporary name, renamed into place when complete
        for f in figs:
            for suffix, make in (("overlay", validation.overlay_figure), ("residuals", validation.residual_figure)):
                fig = make(f)
                save_figure(fig, out / f"{f['run']}_{suffix}.png")
                plt.close(fig)
        write_text(out / "validation.json", to_json(public) + "\n")
        target.commit()
        if not args.json:
            print(f"results written to {target.path}/")
    return 0


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add the `validate` command."""
    p = subparsers.add_parser(
        "validate", help="run the twin on measured runs and compare model vs test",
        description="Drive the twin along each measured run's driven speed and compare battery and wheel "
                    "energies, SOC and per-sample battery power, current and wheel force.",
        epilog=examples("twin validate models/van/examples/measured_nedc.csv",
                        "twin validate models/van/examples/measured_nedc.csv --model forward --out runs/val"))
    p.add_argument("measured", nargs="+", metavar="MEASURED", help="measured-run CSV (sidecar: same stem, .yaml)")
    p.add_argument("--model", choices=["backward", "forward"], default="backward",
                   help="backward (fast, default) or forward (MuJoCo on the dyno)")
    p.add_argument("--scene", default="scenes/dyno.xml", help="scene for the forward model (default scenes/dyno.xml)")
    p.add_argument("--gears", metavar="STRATEGY", default=None,
                   help="gear strategy where the run logs no gears (default: the sidecar cycle's, else the "
                        "parameter file's)")
    p.add_argument("--smooth", type=finite_number("--smooth"), default=None, metavar="S",
                   help="average the measured speed over S seconds before driving it (default 1 backward, "
                        "0.5 forward; 0 = off)")
    p.add_argument("--lookahead", type=finite_number("--lookahead"), default=0.0, metavar="S",
                   help="forward driver's look-ahead on the measured trace, s (default 0: the trace is what the "
                        "van did)")
    p.add_argument("--step", type=finite_number("--step", positive=True), default=1.0, metavar="S",
                   help="backward model's interval, s (default 1)")
    p.add_argument("--out", metavar="DIR", help="write validation.json and the overlay and residual plots here")
    p.add_argument("--force", action="store_true", help="replace an existing --out folder")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    add_vehicle_options(p)
    p.set_defaults(func=cmd_validate)
    return p
