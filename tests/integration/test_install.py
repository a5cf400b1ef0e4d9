"""The twin installed from its wheel (not editable) runs from any folder: the model files, the motor map
and the scenes travel as package data and are found without the checkout."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest


@pytest.fixture(scope="module")
def installed(tmp_path_factory, root) -> Path:  # noqa: ANN001
    """The project's wheel, built and installed (without dependencies) into a fresh folder."""
    base = tmp_path_factory.mktemp("wheel")
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(base / "dist"),
                            str(root)], capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stderr[-2000:]
    (wheel,) = (base / "dist").glob("*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for must in ("twin/_data/models/van/params.yaml", "twin/_data/models/van/study_figures.yaml",
                 "twin/_data/models/van/study_targets.yaml", "twin/_data/models/van/study_fit.yaml",
                 "twin/_data/models/van/examples/measured_nedc.csv", "twin/backward/model.py",
                 "twin/forward/model.py", "twin/_data/models/van/motor_map.csv",
                 "twin/_data/models/van/maps/mc_ac25.csv", "twin/_data/models/van/maps/MC_AC25.m",
                 "twin/_data/models/van/maps/ADVISOR-license.txt",
                 "twin/_data/models/van/van.xml", "twin/_data/scenes/dyno.xml", "twin/_data/scenes/road.xml",
                 "twin/_data/scenes/common/visual.xml", "twin/data/cycles/nedc.csv", "controllers/pi_driver.py"):
        assert must in names, f"{must} is missing from the wheel"
    target = base / "site"
    inst = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target),
                           str(wheel)], capture_output=True, text=True, timeout=300)
    assert inst.returncode == 0, inst.stderr[-2000:]
    return target


def _run(site: Path, cwd: Path, *argv: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(site)}
    return subprocess.run([sys.executable, *argv], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_the_installed_twin_runs_from_another_folder(installed, tmp_path) -> None:  # noqa: ANN001
    r = _run(installed, tmp_path, "-c", "import twin, pathlib; p = twin.load_vehicle(); "
             "print(pathlib.Path(twin.__file__).parent); print(p.motor_map_path)")
    assert r.returncode == 0, r.stderr
    pkg, motor_map = r.stdout.split()
    assert Path(pkg) == installed / "twin"  # the installed copy, not the checkout
    assert Path(motor_map).is_relative_to(installed) and Path(motor_map).is_file()
    r = _run(installed, tmp_path, "-m", "twin", "check")
    assert r.returncode == 0, r.stderr
    # the README's headline command, with the scene by name
    r = _run(installed, tmp_path, "-m", "twin", "run", "dyno", "--cycle", "nedc", "--fr", "4.3", "--json")
    assert r.returncode == 0, r.stderr
    assert '"model": "forward"' in r.stdout
    # the study's targets and the study fit, from the package data (their files named relative to them)
    data = installed / "twin" / "_data" / "models" / "van"
    r = _run(installed, tmp_path, "-m", "twin", "calibrate", "--targets", str(data / "study_targets.yaml"),
             "--params", str(data / "study_fit.yaml"))
    assert r.returncode == 0 and "20 target(s)" in r.stdout and "within 2 sigma" in r.stdout, r.stderr
    assert not any(tmp_path.iterdir())  # nothing written where it was not asked for
