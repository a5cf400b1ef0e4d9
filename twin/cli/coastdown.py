"""`twin coastdown MEASURED [MEASURED ...]`: road-load coefficients F0, F1, F2 from coast-down runs."""

from __future__ import annotations

import argparse
from typing import Any

from twin.cli.common import add_vehicle_options, examples, finite_number, write_file_output
from twin.errors import TwinInputError


def fit_measured(paths: list[str], args: argparse.Namespace, band_kmh: float) -> tuple[list[Any], Any, dict[str, Any]]:
    """Read coast-down runs and fit F0, F1, F2 by the speed bands: the van of the first run (its sidecar,
    then --params / --set / --fr), the equivalent mass --mass or the van's in neutral.

    Returns:
        The runs (`twin.lab.measured.MeasuredRun`), their parameters and `twin.lab.coastdown.fit_coastdown`'s result.
    """
    from twin.cli.validate import params_for_run
    from twin.lab.coastdown import fit_coastdown
    from twin.lab.measured import read_measured
    from twin.physics.vehicle import neutral_equivalent_mass_kg

    runs = [read_measured(m) for m in paths]
    params = params_for_run(args, runs[0])
    m_eq = args.mass if args.mass is not None else neutral_equivalent_mass_kg(params)
    fit = fit_coastdown([(r.time_s, r.speed_mps, f"coast-down '{r.source}'") for r in runs], m_eq, band_kmh)
    return runs, params, fit


def cmd_coastdown(args: argparse.Namespace) -> int:
    """Read every run, fit the coefficients by GTR 15's speed bands, print them in parameter-file form."""
    from twin.lab.coastdown import params_yaml_text
    from twin.io import claim_output, to_json

    if args.band <= 0:
        raise TwinInputError(f"--band must be > 0 km/h, got {args.band:g}")
    target = None
    if args.out is not None:  # claimed before any work: the rule of every output (twin.io.claim_output)
        target = claim_output(args.out, flag="--out", folder=False, force=args.force)
    runs, _, fit = fit_measured(args.measured, args, args.band)
    m_eq = fit["m_eq_kg"]
    text = params_yaml_text(fit, [r.source for r in runs])
    if args.json:
        print(to_json(fit))
    else:
        print(f"{len(runs)} run(s), equivalent mass in neutral {m_eq:.1f} kg, {len(fit['bands'])} bands")
        print(f"{'v [km/h]':>9} {'coast [s]':>10} {'F [N]':>9} {'fit [N]':>9} {'resid [N]':>10}")
        for b in fit["bands"]:
            print(f"{b['speed_kmh']:9.0f} {b['coast_time_s']:10.3f} {b['force_n']:9.2f} {b['fitted_force_n']:9.2f} "
                  f"{b['residual_n']:+10.2f}")
        for k, (lo, hi) in fit["ci95"].items():
            print(f"{k}: {fit['coefficients'][k]:.5g} (95 % interval {lo:.5g} .. {hi:.5g})")
        print(text, end="")
    write_file_output(args, target, text, "coefficients")
    return 0


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add the `coastdown` command."""
    p = subparsers.add_parser(
        "coastdown", help="fit road-load F0, F1, F2 to coast-down runs (GTR 15 Annex 4, SAE J2263)",
        description="Fit F = f0 + f1 v + f2 v^2 to coast-down runs (speed vs time in neutral) by the speed bands "
                    "of GTR 15 Annex 4, with the van's rotating inertia in neutral.",
        epilog=examples("twin coastdown models/van/examples/coastdown_dyno.csv --out road_load.yaml"))
    p.add_argument("measured", nargs="+", metavar="MEASURED", help="coast-down run CSV (time_s, speed_*)")
    p.add_argument("--band", type=finite_number("--band"), default=5.0, metavar="KMH",
                   help="half width dv of the speed bands v_j +/- dv (default 5 km/h)")
    p.add_argument("--mass", type=finite_number("--mass", positive=True), metavar="KG",
                   help="equivalent mass of the coasting van (default: test mass + rotating inertia in neutral)")
    p.add_argument("--out", metavar="FILE", help="write the road_load block (parameter-file form) here")
    p.add_argument("--force", action="store_true", help="overwrite --out")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_vehicle_options(p)
    p.set_defaults(func=cmd_coastdown)
    return p
