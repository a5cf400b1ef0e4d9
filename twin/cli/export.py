"""`twin export pybamm RUN_DIR --out FILE`: the pack's current of a saved run as PyBaMM takes it, and
`twin pybamm RUN_DIR --out DIR`: that profile run through a PyBaMM cell model beside the twin
(`twin.export.pybamm`; PyBaMM is the optional extra `pip install -e '.[battery]'`)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from twin.cli.common import check_outputs, finite_number
from twin.errors import TwinInputError

CELL_FILES = ("summary.json", "cell.csv", "profile.csv", "cell.png")
"""Files of a `twin pybamm` folder (an existing one is replaced whole by --force)."""


def cmd_export_pybamm(args: argparse.Namespace) -> int:
    """Write the per-cell current profile CSV."""
    from twin.export import pybamm as xp
    from twin.io import claim_output, write_text

    pack = xp.load_pack(args.pack)
    target = claim_output(args.out, flag="--out", folder=False, force=args.force)  # before any work
    profile, _ = xp.export_run(args.run_dir, pack, args.dt)
    write_text(target.path, xp.profile_text(profile))
    target.commit()
    m = profile.meta
    print(f"profile written to {target.path}: {profile.time_s.size} points, {profile.duration_s:g} s, per cell "
          f"{profile.charge_ah():.6g} Ah net ({m['cells_in_series']}s{m['cells_in_parallel']}p of "
          f"{m['parameter_set']}; the twin's pack: {m['twin_charge_net_ah']:.6g} Ah)")
    return 0


def cmd_pybamm(args: argparse.Namespace) -> int:
    """Export the profile, run it through PyBaMM, write the comparison folder."""
    from twin.export import pybamm as xp
    from twin.io import save_figure, to_json, write_text

    pack = xp.load_pack(args.pack)
    model = xp.check_model(args.model) if args.model else pack.model
    if xp.pybamm_version() is None:
        raise TwinInputError("PyBaMM is not installed: pip install -e '.[battery]' (the optional extra)")
    out = check_outputs(args.out, CELL_FILES, args.force)
    profile, series = xp.export_run(args.run_dir, pack, args.dt)
    cell = xp.run_cell_model(profile, pack, model=model, parameter_set=args.parameter_set,
                             initial_soc=_initial_soc(args.initial_soc, profile))
    table = xp.comparison_table(cell, series, pack)
    f = cell.figures
    summary = {"profile": {k: v for k, v in profile.meta.items()}, "pybamm": f}
    import pandas as pd

    write_text(out.tmp / "profile.csv", xp.profile_text(profile))
    write_text(out.tmp / "cell.csv", pd.DataFrame(table).to_csv(index=False, float_format="%.8g"))
    write_text(out.tmp / "summary.json", to_json(summary) + "\n")
    save_figure(_plot(table, f, profile.meta), out.tmp / "cell.png")
    out.commit()
    if args.json:
        print(to_json(summary))
    else:
        q, e = f["charge_pack_ah"], f["energy_pack_terminal_wh"]
        print(f"PyBaMM {f['pybamm_version']} {f['model']} ({f['parameter_set']}, {f['cells_in_series']}s"
              f"{f['cells_in_parallel']}p) on {profile.meta.get('cycle', '?')}: {f['pybamm_time_s']:.1f} s "
              f"({f['pybamm_cpu_s']:.1f} s CPU)")
        soc = f["initial_soc"]
        print(f"  initial SOC: twin {100 * soc['twin']:.1f} %, cell {100 * soc['cell']:.1f} %")
        print(f"  charge throughput, pack: twin {q['twin']:.4f} Ah, PyBaMM {q['pybamm']:.4f} Ah "
              f"({100 * q['rel_difference']:+.4f} %)")
        print(f"  energy at the terminals, pack: twin {e['twin']:.1f} Wh, PyBaMM {e['pybamm']:.1f} Wh "
              f"({100 * e['rel_difference']:+.2f} %)")
        h, v = f["heat_pack_wh"], f["cell_voltage_v"]
        print(f"  heat, pack: twin {h['twin']:.1f} Wh, PyBaMM {h['pybamm']:.1f} Wh; cell voltage "
              f"{v['min']:.3f}..{v['max']:.3f} V (limits {v['limits'][0]:g}..{v['limits'][1]:g} V)")
        print(f"results written to {out.path}/")
    return 0


def _initial_soc(text: str | None, profile: Any) -> float | None:
    """--initial-soc: None (the pack file's), 'run' (the run's own) or a number in (0, 1]."""
    from twin.export.pybamm import check_soc

    if text is None:
        return None
    if text == "run":
        return float(profile.meta["initial_soc"])
    try:
        value = float(text)
    except ValueError:
        value = text
    return check_soc(value, "--initial-soc")


def _plot(table: dict[str, Any], f: dict[str, Any], meta: dict[str, Any]):  # noqa: ANN202 - Figure
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9.0, 8.0), dpi=100)
    axs = fig.subplots(4, 1, sharex=True)
    t = table["time_s"]
    axs[0].plot(t, table["current_a"], lw=0.6, color="0.3")
    axs[0].set_ylabel("current per cell [A]")
    axs[1].plot(t, table["voltage_twin_v"], lw=0.8, label="twin (pack ÷ cells in series)")
    axs[1].plot(t, table["voltage_pybamm_v"], lw=0.8, label=f"PyBaMM {f['model']}")
    axs[1].set_ylabel("cell voltage [V]")
    axs[1].legend(loc="lower left", fontsize=8)
    axs[2].plot(t, 100 * table["soc_twin"], lw=0.8, label="twin")
    axs[2].plot(t, 100 * table["soc_pybamm"], lw=0.8, label="PyBaMM")
    axs[2].set_ylabel("SOC [%]")
    axs[2].legend(loc="lower left", fontsize=8)
    axs[3].plot(t, table["heat_twin_w"], lw=0.6, label="twin (R0 loss ÷ cells)")
    axs[3].plot(t, table["heat_pybamm_w"], lw=0.6, label="PyBaMM total heating")
    axs[3].set_ylabel("heat per cell [W]")
    axs[3].set_xlabel("time [s]")
    axs[3].legend(loc="upper left", fontsize=8)
    e = f["energy_pack_terminal_wh"]
    fig.suptitle(f"{meta.get('vehicle', '?')} on {meta.get('cycle', '?')}: {f['parameter_set']} cells, "
                 f"{f['cells_in_series']}s{f['cells_in_parallel']}p; pack energy twin {e['twin']:.0f} Wh, "
                 f"PyBaMM {e['pybamm']:.0f} Wh ({100 * e['rel_difference']:+.1f} %)", fontsize=10)
    fig.tight_layout()
    return fig


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("run_dir", metavar="RUN_DIR", help="a saved run folder (twin run ... --out DIR)")
    p.add_argument("--dt", type=finite_number("--dt"), metavar="S",
                   help="resample to bins of S seconds (each the mean current of its bin; must divide the run's "
                        "length); default: the run's own control steps")
    p.add_argument("--pack", metavar="YAML", help="the pack as PyBaMM cells (default models/van/pybamm.yaml)")
    p.add_argument("--force", action="store_true", help="replace an existing --out")


def register(subparsers: Any) -> None:
    """Add the `export` command (sub-command `pybamm`) and the `pybamm` command."""
    p = subparsers.add_parser("export", help="hand a saved run to another tool (pybamm: the pack's current per "
                              "cell)", description="Hand a saved run to another tool.",
                              epilog="example: twin export pybamm runs/w1 --out w1_cell.csv --dt 1")
    sub = p.add_subparsers(dest="target", metavar="TARGET", parser_class=type(p))
    q = sub.add_parser(
        "pybamm", help="the pack's current per cell as PyBaMM takes it (2-column CSV with # metadata)",
        description="Write the pack's current of a saved run as PyBaMM's drive-cycle input takes it: time from "
                    "0 s, current per cell (pack current / cells in parallel), positive = discharge; columns "
                    "'Time [s],Current [A]', after '# key: value' lines (vehicle, cycle, cells in series and "
                    "parallel, initial SOC, ambient temperature, the twin's own Ah and Wh figures). Points sit "
                    "at the middle of each step with the ends held, so that PyBaMM's linear interpolation "
                    "passes exactly the twin's charge.",
        epilog="example: twin export pybamm runs/w1 --out w1_cell.csv --dt 1",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    _common(q)
    q.add_argument("--out", metavar="FILE", required=True, help="the CSV to write")
    q.set_defaults(func=cmd_export_pybamm)
    p.set_defaults(func=lambda a: _no_target(p))

    r = subparsers.add_parser(
        "pybamm", help="run a saved run's pack current through a PyBaMM cell model, beside the twin",
        description="Export a saved run's pack current per cell (as `twin export pybamm`), run it through a "
                    "PyBaMM model (SPMe or DFN, lumped thermal) with a named parameter set, and write the "
                    "cell's voltage, SOC and heat beside the twin's (cell.csv, cell.png, summary.json, "
                    "profile.csv). The charge throughput agrees with the twin's by construction; the energy "
                    "difference is PyBaMM's voltage against the twin's Tremblay pack. Needs the optional "
                    "extra: pip install -e '.[battery]'.",
        epilog="example: twin pybamm runs/w1 --out runs/w1_cell --dt 1",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    _common(r)
    r.add_argument("--out", metavar="DIR", required=True, help="the folder to write")
    r.add_argument("--model", metavar="NAME", help="SPMe or DFN (default: the pack file's)")
    r.add_argument("--parameter-set", metavar="NAME", help="PyBaMM parameter set (default: the pack file's)")
    r.add_argument("--initial-soc", metavar="SOC|run", help="the cell's SOC at the start, in (0, 1], or 'run' for the "
                   "run's own (default: the pack file's, 0.95: a full Chen2020 cell stops PyBaMM at the first braking)")
    r.add_argument("--json", action="store_true", help="print the summary as JSON")
    r.set_defaults(func=cmd_pybamm)


def _no_target(p: argparse.ArgumentParser) -> int:
    p.print_help(sys.stderr)
    raise TwinInputError("twin export: name what to export (pybamm)")
