"""`twin model --export FILE.xml` (the MJCF the forward model steps) and `twin examples` (the example files).

Both write under the one output rule (`twin.io.claim_output`): an existing target is refused without
`--force`, and the file or folder appears whole or not at all. `twin model --export` also refuses a
folder that does not exist (it writes one file, it does not make folders).
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path
from typing import Any

from twin.cli.common import add_vehicle_options, load_params_for
from twin.errors import TwinInputError

EXAMPLES_DIR = "twin-examples"
"""`twin examples`' default folder (in the working folder)."""


def cmd_model(args: argparse.Namespace) -> int:
    """Write the MJCF of the forward model: the scene with the parameters applied, the compiled options."""
    from twin.io import claim_output, write_text

    if args.export is None:
        raise TwinInputError("twin model needs --export FILE.xml (the MJCF the forward model steps)")
    if not str(args.export).strip():
        raise TwinInputError("--export needs a path")
    path = Path(args.export)
    if path.suffix.lower() != ".xml":
        raise TwinInputError(f"--export: {str(path)!r} must end in .xml (MuJoCo picks its decoder by the extension)")
    if not path.parent.is_dir():
        raise TwinInputError(f"--export: the folder '{path.parent}' does not exist")
    params = load_params_for(args)
    from twin.forward.sim import export_mjcf

    target = claim_output(str(path), flag="--export", folder=False, force=args.force)
    xml = export_mjcf(args.scene, params)
    write_text(target.path, xml)
    target.commit()
    print(f"MJCF written to {target.path} (final ratio {params.driveline.final_drive_ratio:g}, time step "
          f"{params.simulation.timestep_s:g} s); open it with: python -m mujoco.viewer --mjcf {target.path}")
    return 0


def example_files() -> list[Path]:
    """The shipped model files and examples (relative to `models/van/`): parameters, maps, study data, examples."""
    from twin.resources import data_root

    root = data_root() / "models" / "van"
    keep = (".yaml", ".csv", ".md", ".xml")
    return sorted(p.relative_to(root) for p in root.rglob("*")
                  if p.is_file() and p.suffix in keep and "__pycache__" not in p.parts)


def cmd_examples(args: argparse.Namespace) -> int:
    """Copy the van's parameter files and the example runs into a folder, for an installed twin."""
    from twin.io import claim_output
    from twin.resources import data_root

    files = example_files()
    target = claim_output(args.out, flag="--out", folder=True, force=args.force, known=("params.yaml",))
    src = data_root() / "models" / "van"
    for rel in files:
        dst = target.tmp / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src / rel, dst)
    target.commit()
    d = target.path
    print(f"{len(files)} files written to {d}/ (the van's parameters, motor map, study figures and example runs)")
    print("try:")
    for cmd in (f"twin validate {d / 'examples' / 'measured_nedc.csv'}",
                f"twin coastdown {d / 'examples' / 'coastdown_dyno.csv'}",
                f"twin run --cycle nedc --model backward --params {d / 'params.yaml'} --set vehicle.mass_kg=1500"):
        print(f"  {cmd}")
    return 0


def register(subparsers: Any) -> None:
    """Add the `model` and `examples` commands."""
    from twin.studies import DEFAULT_SCENE

    p = subparsers.add_parser("model", help="export the MJCF the forward model steps (parameters applied)",
                              description="Write the MJCF of the forward model: the scene with every number of "
                                          "the parameter file applied and the compiled model's options.",
                              epilog="example: twin model --export van_dyno.xml --fr 3.54")
    p.add_argument("--export", metavar="FILE.xml", help="the MJCF file to write (its folder must exist)")
    p.add_argument("--scene", default=DEFAULT_SCENE,
                   help=f"the scene, dyno or road or a path (default {DEFAULT_SCENE})")
    p.add_argument("--force", action="store_true", help="overwrite an existing file")
    add_vehicle_options(p)
    p.set_defaults(func=cmd_model)

    p = subparsers.add_parser("examples", help="copy the van's parameter files and the example runs into a folder",
                              description="Copy the shipped parameter files (params.yaml, motor map, study "
                                          "figures) and the example runs into a folder, to edit or to use "
                                          "with an installed twin.",
                              epilog=f"example: twin examples --out {EXAMPLES_DIR}")
    p.add_argument("--out", default=EXAMPLES_DIR, metavar="DIR", help=f"the folder (default {EXAMPLES_DIR})")
    p.add_argument("--force", action="store_true", help="replace an existing folder of examples")
    p.set_defaults(func=cmd_examples)
