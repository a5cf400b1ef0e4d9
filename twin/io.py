"""Result files: written to a temporary file first and renamed, so nothing is ever half-written."""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from twin.errors import TwinInputError


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if hasattr(x, "item") and not isinstance(x, (str, bytes)):
        try:
            x = x.item()
        except (ValueError, AttributeError):
            pass
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def to_json(obj: Any, indent: int | None = 2) -> str:
    """JSON text of a summary (numpy scalars converted; NaN/inf become null)."""
    return json.dumps(_jsonable(obj), indent=indent)


def prepare_out_dir(path: str | os.PathLike[str]) -> Path:
    """Check that an output folder can be used (created if missing) before any work is done."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise TwinInputError(f"output path '{p}' exists and is not a folder")
    parent = p if p.exists() else p.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not os.access(parent, os.W_OK):
        raise TwinInputError(f"output folder '{p}' is not writable")
    return p


def check_writable_file(path: str | os.PathLike[str], force: bool = True) -> Path:
    """Check that a file can be written (folder exists and is writable; refuse to overwrite unless force)."""
    p = Path(path)
    if p.exists() and p.is_dir():
        raise TwinInputError(f"output file '{p}' is a folder")
    if p.exists() and not force:
        raise TwinInputError(f"output file '{p}' exists (pass --force to overwrite)")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise TwinInputError(f"output folder '{parent}' does not exist")
    if not os.access(parent, os.W_OK):
        raise TwinInputError(f"output folder '{parent}' is not writable")
    return p


def atomic_write(path: str | os.PathLike[str], writer: Callable[[str], None]) -> None:
    """Call `writer(tmp_path)` to produce a file, then rename it over `path` (same folder)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp" + p.suffix, dir=p.parent)
    os.close(fd)
    try:
        writer(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600 files; results are ordinary files
        os.replace(tmp, p)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_text(path: str | os.PathLike[str], text: str) -> None:
    """Atomically write a text file."""
    atomic_write(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))
