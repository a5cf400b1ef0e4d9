"""`twin calibrate [MEASURED ...] [--targets FILE] --fit KEY[,KEY...]`: parameters fitted to measured runs
and scalar targets (backward model)."""

from __future__ import annotations

import argparse
import os
import shlex
from typing import Any

from twin.cli.common import add_vehicle_options, examples, finite_number


def fitted_params_text(base: Any, fit: dict[str, Any], sources: list[str], out_dir: str | None = None,
                       command: str | None = None) -> tuple[str, Any]:
    """The complete fitted parameter file (loadable by --params) with its provenance as comments; the files
    it names (motor map, study figures) relative to `out_dir`, where it will live, else absolute."""
    import yaml

    from twin.config import apply_overrides, to_dict

    fitted = apply_overrides(base, [f"{k}={v!r}" for k, v in fit["fitted"].items()])
    data = to_dict(fitted)

    def where(path: Any) -> str:
        return os.path.relpath(path, os.path.abspath(out_dir)) if out_dir is not None else str(path)

    data["motor"]["map_file"] = where(fitted.motor_map_path)
    data["stated"]["figures_file"] = where(fitted.study_figures_path)
    lines = [f"# fitted by `twin calibrate` (backward model, {fit['loss']} loss) to: {', '.join(sources)}"]
    if command:
        lines.append(f"#   command: {command}")
    check = fit.get("forward_check")
    if check is not None and check["confirmed"] is not None:
        worst = max(abs(r["forward_net_diff_pct"]) for r in check["runs"] if r["forward_net_diff_pct"] is not None)
        lines.append(f"#   forward check: {'confirmed' if check['confirmed'] else 'NOT confirmed'} (net battery energy "
                     f"off by at most {worst:.2f} %, tolerance {check['tolerance_pct']:g} %)")
    for k in fit["keys"]:
        lines.append(f"#   {k}: {fit['start'][k]:.6g} -> {fit['fitted'][k]:.6g} +/- {fit['standard_error'][k]:.3g} "
                     f"(bounds {fit['bounds'][k][0]:.6g} .. {fit['bounds'][k][1]:.6g})")
    for w in fit["warnings"]:
        lines.append(f"#   warning: {w}")
    return "\n".join(lines) + "\n" + yaml.safe_dump(data, sort_keys=False), fitted


def command_text(args: argparse.Namespace) -> str:
    """The command line of this fit, as a user would type it (for the fitted file's provenance)."""
    argv = ["twin", "calibrate", *args.measured]
    for flag, value in (("--targets", args.targets), ("--fit", args.fit), ("--params", args.params),
                        ("--fr", args.fr)):
        if value is not None:
            argv += [flag, f"{value:g}" if isinstance(value, float) else str(value)]
    for flag, values in (("--bounds", args.bounds), ("--set", args.overrides)):
        for v in values:
            argv += [flag, v]
    if args.out is not None:
        argv += ["--out", args.out] + (["--force"] if args.force else [])
    if args.loss != "soft_l1":
        argv += ["--loss", args.loss]
    if args.smooth is not None:
        argv += ["--smooth", f"{args.smooth:g}"]
    return shlex.join(argv)


def _run_rows(runs: list[Any], before: list[dict[str, Any]], after: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per run: the validation figures before and after the fit."""
    from twin.lab.calibration import figure_row

    table = []
    for run, b, a in zip(runs, before, after):
        rb, ra = figure_row(b), figure_row(a)
        table.append({"run": run.name, **{q: [v, ra.get(q)] for q, v in rb.items()}})
    return table


def cmd_calibrate(args: argparse.Namespace) -> int:
    """Read every run, the targets, keys and bounds first; fit; print the before/after tables; write the file.
    Without --fit (targets only) the targets are evaluated for the parameter set as given."""
    from twin.lab import calibration
    from twin.cli.common import check_outputs, write_file_output
    from twin.cli.validate import params_for_run
    from twin.config import load_vehicle
    from twin.errors import TwinInputError
    from twin.io import claim_output, to_json
    from twin.lab.measured import read_measured

    if not args.measured and args.targets is None:
        raise TwinInputError("calibrate: give MEASURED runs, --targets FILE, or both")
    if args.fit is None and (args.measured or args.out is not None):
        raise TwinInputError("calibrate: --fit KEY[,KEY...] is needed to fit measured runs or to write --out")
    keys = [k.strip() for k in (args.fit or "").split(",") if k.strip()]
    if args.smooth is not None and args.smooth < 0:
        raise TwinInputError(f"--smooth must be >= 0 s, got {args.smooth:g}")
    if args.check == "forward" and not args.measured:
        raise TwinInputError("--check forward needs MEASURED runs (it validates the fit on them)")
    if args.plots is not None and args.fit is None:
        raise TwinInputError("calibrate: --plots shows a fit; it needs --fit KEY[,KEY...]")
    target = None
    if args.out is not None:  # claimed before any work: the rule of every output (twin.io.claim_output)
        target = claim_output(args.out, flag="--out", folder=False, force=args.force)
    plots = check_outputs(args.plots, PLOT_FILES, args.force, flag="--plots")
    base = load_vehicle(args.params, list(args.overrides) + ([f"driveline.final_drive_ratio={args.fr!r}"]
                                                           if args.fr is not None else []))
    for k in keys:
        calibration.get_dotted(base, k)
        if k.startswith("motor.loss_model.") and base.motor.loss_source != "model":
            raise TwinInputError(f"--fit {k}: the loss model acts only with motor.loss_source: model "
                                 f"(add --set motor.loss_source=model)")
    bounds = calibration.parse_bounds(args.bounds, keys)
    if args.check == "forward":  # a scene the forward model cannot use is refused before the fit
        from twin.cli.common import check_scene

        check_scene(args.scene, base)
    targets = None
    if args.targets is not None:
        from twin.lab import targets as tg

        targets = tg.load_targets(args.targets, base)
    runs = [read_measured(m) for m in args.measured]
    bases = [params_for_run(args, r) for r in runs]
    if args.fit is None:
        return _print_targets_only(args, targets, base)
    extra = [tg.TargetResiduals(targets, base)] if targets is not None else []
    fit = calibration.calibrate(runs, bases, keys, bounds, smooth_s=args.smooth, loss=args.loss, extra=extra)
    prob = fit.pop("_problem")
    import numpy as np

    x0 = np.array([fit["start"][k] for k in keys])
    x1 = np.array([fit["fitted"][k] for k in keys])
    before, after = prob.figures(x0), prob.figures(x1)
    table = _run_rows(runs, before, after)
    fit["before_after"] = table
    if targets is not None:
        fit["targets"] = tg.table(targets, prob.with_keys(base, x0), prob.with_keys(base, x1))
    if not args.json:
        what = ", ".join(x for x in (f"{len(runs)} run(s)" if runs else "",
                                     f"{len(targets.targets)} target(s)" if targets is not None else "") if x)
        print(f"fitted {len(keys)} parameter(s) to {what}, {fit['n_residuals']} residuals, "
              f"{fit['n_evaluations']} model evaluations ({fit['status']})")
        print(f"  {'key':<36} {'start':>12} {'fitted':>12} {'std. error':>11}")
        for k in keys:
            print(f"  {k:<36} {fit['start'][k]:12.6g} {fit['fitted'][k]:12.6g} {fit['standard_error'][k]:11.3g}")
        if len(keys) > 1:
            print("  correlation: " + "; ".join(f"{a} / {b}: {fit['correlation'][a][b]:+.3f}"
                                                for i, a in enumerate(keys) for b in keys[i + 1:]))
        if table:
            print(f"  {'run':<16} {'figure':<28} {'before':>10} {'after':>10}")
        for row in table:
            for q, (b, a) in ((q, v) for q, v in row.items() if q != "run"):
                print(f"  {row['run']:<16} {q:<28} {_num(b)}{_unit(q)} {_num(a)}{_unit(q)}")
        if targets is not None:
            print(_targets_text(fit["targets"], with_before=True))
    fit["validation_verdicts"] = calibration.validation_verdicts(table)
    for v in fit["validation_verdicts"]:
        if v["worse"]:
            fit["warnings"].append(calibration.verdict_text(v))
        elif not args.json:
            print(calibration.verdict_text(v))
    if args.check == "forward":
        check = calibration.forward_check(prob, x0, x1, before, after, args.scene)
        fit["forward_check"] = check
        if check["confirmed"] is False:
            fit["warnings"].append("the forward model contradicts the fit (" + check["criterion"] + ")")
        if not args.json:
            print(forward_check_text(check))
    sources = [r.source for r in runs] + ([f"targets {args.targets}"] if targets is not None else [])
    text, _ = fitted_params_text(base, fit, sources, os.path.dirname(os.path.abspath(args.out)) if args.out else None,
                                 command_text(args))
    if args.json:
        print(to_json(fit))
    else:
        for w in fit["warnings"]:
            print(f"warning: {w}")
    if fit.get("forward_check", {}).get("confirmed") is False:  # a result refused, as a dyno setting that fails
        from twin.errors import ResultRefused

        raise ResultRefused("calibrate --check forward: the forward model contradicts the fit (see the table); "
                              "nothing written (without --check forward the fit is written with its warnings)")
    if plots is not None:  # filled first, put in place last: an interrupted command leaves no output at all
        _write_plots(plots, fit, runs, before, after, targets)
    write_file_output(args, target, text, "fitted parameter file")
    if plots is not None:
        plots.commit()
        if not args.json:
            print(f"plots written to {plots.path}/")
    return 0


PLOT_FILES = ("calibration.json", "correlation.png", "targets.png")
"""What `--plots` writes besides one `<run>_before_after.png` per measured run."""


def _write_plots(plots: Any, fit: dict[str, Any], runs: list[Any], before: list[dict[str, Any]],
                 after: list[dict[str, Any]], targets: Any) -> None:
    """Fill the --plots folder under its temporary name (the caller renames it into place)."""
    import matplotlib.pyplot as plt

    from twin.lab import calibration
    from twin.io import save_figure, to_json, write_text

    out = plots.tmp
    figs = [(f"{r.name}_before_after.png", calibration.before_after_figure(r.name, b, a))
            for r, b, a in zip(runs, before, after)]
    if targets is not None:
        r0 = [t.residual(row["model_before"]) for t, row in zip(targets.targets, fit["targets"])]
        figs.append(("targets.png", calibration.targets_figure(fit["targets"], r0)))
    if len(fit["keys"]) > 1:
        figs.append(("correlation.png", calibration.correlation_figure(fit)))
    for name, fig in figs:
        save_figure(fig, out / name)
        plt.close(fig)
    write_text(out / "calibration.json", to_json(fit) + "\n")


def _num(x: float | None) -> str:
    return f"{'–':>10}" if x is None else f"{x:10.3f}"


def _unit(q: str) -> str:
    return " %" if q.endswith("_pct") else ""


def forward_check_text(check: dict[str, Any]) -> str:
    """The `--check forward` table: per run and figure, the backward and forward models' errors, start and
    fitted, then the verdict."""
    lines = [f"forward check ({check['scene']}): model vs test, start -> fitted",
             f"  {'run':<16} {'figure':<28} {'bwd start':>10} {'bwd fitted':>10} {'fwd start':>10} {'fwd fitted':>10}"]
    for row in check["runs"]:
        for q, f in row["figures"].items():
            lines.append(f"  {row['run']:<16} {q:<28} " + " ".join(_num(x) for x in f["backward"] + f["forward"])
                         + _unit(q))
        for w in row["forward_warnings"]:
            lines.append(f"  {row['run']:<16} forward model warning: {w}")
    nets = [(abs(r["forward_net_diff_pct"]), r["run"]) for r in check["runs"] if r["forward_net_diff_pct"] is not None]
    if check["confirmed"] is None:
        lines.append("forward check: no run logs the battery power, the fit cannot be judged")
    else:
        worst, name = max(nets)
        if check["confirmed"]:
            lines.append(f"the forward model confirms the fit: net battery energy off by at most {worst:.2f} % "
                         f"({name}), within +/-{check['tolerance_pct']:g} %, and no further off than with the start set")
        else:
            for r in check["runs"]:
                if r["confirmed"] is False:
                    why = (f"outside +/-{check['tolerance_pct']:g} %" if abs(r["forward_net_diff_pct"])
                           > check["tolerance_pct"] else "further off than with the start set")
                    lines.append(f"the forward model contradicts the fit on {r['run']}: net battery energy off by "
                                 f"{r['forward_start_net_diff_pct']:+.2f} % with the start set, "
                                 f"{r['forward_net_diff_pct']:+.2f} % fitted ({why})")
    return "\n".join(lines)


def _targets_text(rows: list[dict[str, Any]], with_before: bool) -> str:
    from twin.lab.targets import format_table, met_summary

    return (format_table(rows, with_before) + "\n  " + met_summary(rows)
            + " ('r': (model - target) / sigma, 0 on the allowed side of a bound)")


def _print_targets_only(args: argparse.Namespace, targets: Any, base: Any) -> int:
    """No --fit: the targets evaluated for the parameter set as given."""
    from twin.lab import targets as tg
    from twin.io import to_json

    rows = tg.table(targets, base)
    if args.json:
        print(to_json({"targets": rows}))
    else:
        print(f"{len(rows)} target(s) of {args.targets} for the parameter set as given (no --fit)")
        print(_targets_text(rows, with_before=False))
    return 0


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add the `calibrate` command."""
    from twin.lab.calibration import FORWARD_CHECK_TOLERANCE_PCT

    p = subparsers.add_parser(
        "calibrate", help="fit parameters to measured runs and scalar targets (bounded robust least squares, "
                          "backward model)",
        description="Fit dotted parameter keys to one or more measured runs jointly, on the per-sample residuals "
                    "of battery power, current and wheel force, and/or to scalar targets (--targets: cycle "
                    "energies, savings, SOC, efficiency at constant speed, top speeds, each with its sigma).",
        epilog=examples("twin calibrate models/van/examples/measured_nedc.csv \\\n"
                        "--fit road_load.f0_n,battery.internal_resistance_ohm --out fit.yaml",
                        "twin calibrate --targets models/van/study_targets.yaml       # evaluate only",
                        "twin calibrate --targets models/van/study_targets.yaml \\\n"
                        "--fit road_load.f0_n,road_load.f2_n_per_mps2 --out fit_targets.yaml"))
    p.add_argument("measured", nargs="*", metavar="MEASURED",
                   help="measured-run CSV (sidecar: same stem, .yaml); optional with --targets")
    p.add_argument("--targets", metavar="FILE.yaml",
                   help="scalar targets (kinds: cycle_energy_wh, soc_end_pct, saving_wh, saving_pct, efficiency_pct, "
                        "top_speed_kmh; README) whose residuals in sigmas join the runs'")
    p.add_argument("--fit", metavar="KEY[,KEY...]",
                   help="dotted parameter keys to fit (required with MEASURED; without it --targets are only "
                        "evaluated)")
    p.add_argument("--bounds", action="append", default=[], metavar="KEY=LO:HI",
                   help="bounds of one key (default: start +/- 50 %%, efficiencies <= 1; repeatable)")
    p.add_argument("--loss", choices=["linear", "soft_l1", "huber", "cauchy"], default="soft_l1",
                   help="robust loss of scipy.optimize.least_squares (default soft_l1)")
    p.add_argument("--smooth", type=finite_number("--smooth"), default=None, metavar="S",
                   help="average the measured speed over S seconds (default: as `twin validate --model backward`, "
                        "1; 0 = off)")
    p.add_argument("--check", choices=["forward"], default=None,
                   help="after the fit, validate the start and the fitted set with the forward (MuJoCo) model on "
                        "every run, as `twin validate --model forward` does, and say whether it confirms the fit "
                        f"(net battery energy within +/-{FORWARD_CHECK_TOLERANCE_PCT:g} %% of the test on every run "
                        "and no further off than with the start set); where it contradicts the fit, nothing is "
                        "written and the exit status is 3")
    p.add_argument("--scene", default="scenes/dyno.xml",
                   help="scene of the forward model for --check forward (default scenes/dyno.xml)")
    p.add_argument("--out", metavar="FILE", help="write the complete fitted parameter file here")
    p.add_argument("--plots", metavar="FOLDER",
                   help="write plots here: per run battery power and residual before/after the fit, the targets' "
                        "residuals in sigmas, the correlation matrix; and calibration.json")
    p.add_argument("--force", action="store_true", help="overwrite --out and --plots")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_vehicle_options(p)
    p.set_defaults(func=cmd_calibrate)
    return p
