"""Where the van's model files and the scenes are: in the checkout, or inside the installed package.

A checkout keeps them at the repository root (`models/van/`, `scenes/`); a wheel ships the same two
folders as package data under `twin/_data/` (see `pyproject.toml`), with the same relative layout, so
that the scenes' `<include file="../models/van/van.xml"/>` works in both. Everything that needs a
default file (the parameter file, a scene by name) asks this module, so the twin runs the same from
any working folder.
"""

from __future__ import annotations

import os
from pathlib import Path

from twin.errors import TwinInputError, param

__all__ = ["SCENES", "data_root", "params_path", "scene_names", "scene_path", "study_fit_path", "study_targets_path"]

_PACKAGED = Path(__file__).resolve().parent / "_data"
_CHECKOUT = Path(__file__).resolve().parents[1]
_PARAMS = Path("models") / "van" / "params.yaml"
_STUDY_FIT = Path("models") / "van" / "study_fit.yaml"
_STUDY_TARGETS = Path("models") / "van" / "study_targets.yaml"

SCENES = ("dyno", "road")
"""The scenes shipped with the twin, by name (`twin run dyno --cycle nedc`)."""


def data_root() -> Path:
    """The folder holding `models/van/` and `scenes/`: the installed package's data, else the checkout."""
    for root in (_PACKAGED, _CHECKOUT):
        if (root / _PARAMS).is_file():
            return root
    raise TwinInputError("no parameter file found: the twin's model files (models/van/params.yaml) are missing "
                         f"from this installation; pass {param('params_path')}")


def params_path() -> Path:
    """The shipped parameter file of the GMTA-E1 (`models/van/params.yaml`)."""
    return data_root() / _PARAMS


def study_fit_path() -> Path:
    """The study-fit parameter set (`models/van/study_fit.yaml`): the van fitted to the study's figures,
    an alternative to the Table 1 van, never a replacement."""
    return data_root() / _STUDY_FIT


def study_targets_path() -> Path:
    """The study's figures as scalar targets (`models/van/study_targets.yaml`)."""
    return data_root() / _STUDY_TARGETS


def scene_names() -> list[str]:
    """The names of the shipped scenes."""
    return list(SCENES)


def scene_path(scene: str | os.PathLike[str]) -> Path:
    """A scene given by name (`dyno`, `road`) or by path (an existing MJCF file).

    A path that exists wins over a name, so a file called `dyno` in the working folder is still used;
    a relative path that does not exist here is looked up in the shipped data (`scenes/dyno.xml`,
    as older summaries record it, then works from any folder).

    Raises:
        TwinInputError: neither an existing file nor a shipped scene's name.
    """
    text = os.fspath(scene)
    p = Path(text)
    if p.is_file():
        return p
    if text in SCENES:
        return data_root() / "scenes" / f"{text}.xml"
    if text.strip() and not p.is_absolute() and (data_root() / p).is_file():
        return data_root() / p
    if not text.strip():
        raise TwinInputError(f"no scene given (a name: {', '.join(SCENES)}, or an MJCF file)")
    if p.suffix or len(p.parts) > 1:
        raise TwinInputError(f"scene '{text}' does not exist (shipped scenes by name: {', '.join(SCENES)})")
    raise TwinInputError(f"scene '{text}' is neither a file nor a shipped scene (names: {', '.join(SCENES)})")
