"""Result files and run folders.

Every file is written to a temporary name and renamed, so nothing is ever half-written. Every output
a command writes (a results folder, a video, a report) is claimed first with `claim_output`, before
any work: one rule for all of them (an existing target is refused without --force, an empty path is an
error, the parent folder is created and the name tried for real, and a lock keeps a second process off
the same target). A claimed folder is filled under a temporary name and renamed into place by
`OutputTarget.commit`, so it is complete or absent; `release_outputs` (called by the CLI on every
exit, Ctrl-C and SIGTERM included) removes whatever was not committed. A run folder
(`twin run ... --out DIR`) is written by `write_run_dir` and read back by `find_trajectory`,
`read_summary`, `load_run_params` and `resolve_scene` (used by `twin render`); the forward run's
`trajectory.npz` is written by `save_trajectory` and read by `read_trajectory`. This module is the only
place that knows their layout.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import shutil
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from twin.errors import TwinInputError, param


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


# ----------------------------------------------------------------------------------------------- claimed outputs

try:  # POSIX advisory locks; where there are none (Windows) the temp-folder rename still keeps runs apart
    import fcntl
except ImportError:  # pragma: no cover - not POSIX
    fcntl = None  # type: ignore[assignment]

_LIVE: list[OutputTarget] = []


class OutputTarget:
    """A file or folder claimed by `claim_output`: written under `tmp`, put in place by `commit`.

    Attributes:
        path: where the output ends up.
        folder: True for a results folder, False for a single file.
        tmp: the temporary folder to fill (folders only; created next to `path`).
    """

    def __init__(self, path: Path, folder: bool, lock_fd: int | None) -> None:
        self.path = path
        self.folder = folder
        self._lock_fd = lock_fd
        self._lock_path: Path | None = None
        self.tmp: Path | None = (Path(tempfile.mkdtemp(prefix=_leftover_prefix(path, "tmp"), dir=path.parent))
                                 if folder else None)
        self.committed = False
        _LIVE.append(self)

    def commit(self) -> Path:
        """Rename the filled temporary folder into place (replacing a --force'd old one) and unlock."""
        if self.folder and self.tmp is not None and not self.committed:
            old = None
            if self.path.exists():
                old = Path(tempfile.mkdtemp(prefix=_leftover_prefix(self.path, "old"), dir=self.path.parent))
                os.rename(self.path, old / "x")
            os.chmod(self.tmp, 0o777 & ~_umask())  # mkdtemp makes 0700 folders; results are ordinary folders
            os.rename(self.tmp, self.path)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
        self.committed = True
        self.release()
        return self.path

    def release(self) -> None:
        """Remove the temporary folder unless committed, and drop the lock (idempotent)."""
        if self.tmp is not None and not self.committed and self.tmp.exists():
            shutil.rmtree(self.tmp, ignore_errors=True)
        if self._lock_fd is not None:
            if self._lock_path is not None:
                try:
                    os.unlink(self._lock_path)
                except OSError:
                    pass
            os.close(self._lock_fd)
            self._lock_fd = None
        if self in _LIVE:
            _LIVE.remove(self)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def release_outputs() -> None:
    """Remove every uncommitted temporary output and drop every lock (the CLI calls this on exit)."""
    for target in list(_LIVE):
        target.release()


def _looks_like_output(folder: Path, known: Sequence[str]) -> bool:
    try:
        entries = {e.name for e in os.scandir(folder)}
    except OSError:
        return False
    return not entries or bool(entries & set(known)) or any(
        (folder / sub / "summary.json").is_file() for sub in ("forward", "backward"))


def claim_output(path: str | os.PathLike[str] | None, *, flag: str, folder: bool, force: bool = False,
                 known: Sequence[str] = ("summary.json",)) -> OutputTarget:
    """Claim an output before any work is done: the one rule of every command that writes.

    Refuses an empty path, an existing target without `force`, a folder where a file is wanted and the
    other way round, and (with `force`) replacing a non-empty folder that holds none of the `known`
    result files (so `--out . --force` cannot wipe a project). Creates the parent folder and tries the
    name for real (a name too long, a parent below a regular file, no permission), then takes a lock,
    so that a second process claiming the same target is refused instead of mixing its files in.

    Args:
        path: the --out / --video value.
        flag: the option's name for messages ('--out').
        folder: a results folder (filled under a temporary name) rather than one file.
        force: replace an existing target.
        known: file names that mark an existing folder as earlier results of the twin.

    Raises:
        TwinInputError: one line naming the path and the problem.
    """
    if path is None or not str(os.fspath(path)).strip():
        raise TwinInputError(f"{flag} needs a path, got an empty one")
    p = Path(os.fspath(path))
    what = "folder" if folder else "file"
    try:
        exists = p.exists() or p.is_symlink()
    except OSError as exc:  # a name too long for the file system (Path.exists raises it)
        raise TwinInputError(f"{flag} '{p}': cannot create this {what}: {exc.strerror or exc}") from None
    if exists:
        if folder and not p.is_dir():
            raise TwinInputError(f"{flag} '{p}' exists and is not a folder")
        if not folder and p.is_dir():
            raise TwinInputError(f"{flag} '{p}' is a folder, not a file")
        if not force:
            raise TwinInputError(f"{flag} '{p}' exists (pass {param('force')} to replace it)")
        if folder and not _looks_like_output(p, known):
            raise TwinInputError(f"{flag} '{p}' is a folder that holds no results of the twin; "
                                 f"it is not replaced, even with {param('force')} (name a new folder)")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        if not p.exists():  # try the name itself: too long, bad characters, read-only file system
            if folder:
                p.mkdir()
                p.rmdir()
            else:
                with open(p, "x"):
                    pass
                p.unlink()
    except OSError as exc:
        raise TwinInputError(f"{flag} '{p}': cannot create this {what}: {exc.strerror or exc}") from None
    if not os.access(p.parent, os.W_OK):
        raise TwinInputError(f"{flag} '{p}': the folder '{p.parent}' is not writable")
    fd, lock_path = _lock(p, flag)
    if fd is not None:  # the lock is ours: what a killed writer of this target left is stale
        removed = remove_leftovers(p)
        if removed:
            print(f"warning: {flag} '{p}': removed what an interrupted twin process left "
                  f"({', '.join(removed)})", file=sys.stderr)
    target = OutputTarget(p, folder, fd)
    target._lock_path = lock_path
    return target


def _target_digest(p: Path) -> str:
    """A short hash of a target's name: its lock file and temporaries carry it (long names fit)."""
    return hashlib.sha1(os.fsencode(p.resolve().name)).hexdigest()[:16]


def _leftover_prefix(p: Path, kind: str) -> str:
    """`.twin-tmp-<target hash>-<pid>-`: a temporary of target `p` made by this process."""
    return f".twin-{kind}-{_target_digest(p)}-{os.getpid()}-"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def remove_leftovers(p: Path) -> list[str]:
    """Remove the temporaries (`.twin-tmp-`, `.twin-old-`) of target `p` whose process is gone (a SIGKILL
    leaves them; no handler runs). Called with the target's lock held, so no live writer owns them.
    Returns the names removed."""
    pattern = re.compile(rf"^\.twin-(?:tmp|old)-{_target_digest(p)}-(\d+)-")
    removed = []
    try:
        entries = list(os.scandir(p.parent))
    except OSError:
        return removed
    for e in entries:
        m = pattern.match(e.name)
        if not m or int(m.group(1)) == os.getpid() or _pid_alive(int(m.group(1))):
            continue
        try:
            if e.is_dir(follow_symlinks=False):
                shutil.rmtree(e.path)
            else:
                os.unlink(e.path)
        except OSError:
            continue
        removed.append(e.name)
    return sorted(removed)


def _lock(p: Path, flag: str) -> tuple[int | None, Path | None]:
    """An exclusive lock on `p`'s lock file (next to it, named by a hash so long names fit)."""
    if fcntl is None:
        return None, None
    lock_path = p.parent / f".twin-lock-{_target_digest(p)}"
    while True:
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise TwinInputError(f"{flag} '{p}' is being written by another twin process; wait for it or "
                                 "choose another path") from None
        try:
            same = os.fstat(fd).st_ino == os.stat(lock_path).st_ino
        except FileNotFoundError:
            same = False
        if same:  # not unlinked by a process that released it meanwhile
            return fd, lock_path
        os.close(fd)


def check_writable_file(path: str | os.PathLike[str], force: bool = True) -> Path:
    """Check that a file can be written (folder exists and is writable; refuse to overwrite unless force)."""
    p = Path(path)
    if p.exists() and p.is_dir():
        raise TwinInputError(f"output file '{p}' is a folder")
    if p.exists() and not force:
        raise TwinInputError(f"output file '{p}' exists (pass {param('force')} to overwrite)")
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
    # a short temporary name: the target's own name may already be near the file system's limit
    fd, tmp = tempfile.mkstemp(prefix=_leftover_prefix(p, "tmp"), suffix=p.suffix, dir=p.parent)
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


def save_figure(fig: Any, path: str | os.PathLike[str]) -> None:
    """Save a matplotlib figure as PNG atomically."""
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))


# ----------------------------------------------------------------------------------------------- run folders


COMMAND_LINE: list[str] | None = None
"""The command line of this process's `twin` command (set by `twin.cli.main`; None from Python)."""


def provenance(params: Any = None) -> dict[str, Any]:
    """Where a result comes from: versions, command line, vehicle, UTC time (summary.json's ``provenance``).

    Kept apart from the run's figures (the golden results compare `RunResult.summary`, which has none of it).
    """
    import datetime
    import platform
    import shlex
    from importlib import metadata

    import numpy as np

    def version(dist: str) -> str | None:
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            return None

    cmd = COMMAND_LINE
    return {
        "twin_version": getattr(sys.modules.get("twin"), "__version__", None),  # imported first, always
        "mujoco_version": version("mujoco"),
        "numpy_version": np.__version__,
        "python_version": platform.python_version(),
        "command": shlex.join(cmd) if cmd is not None else None,
        "vehicle": getattr(params, "name", None),
        "utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def write_run_dir(out_dir: str | os.PathLike[str], results: Sequence[Any], params: Any,
                  figures: Sequence[tuple[str, Callable[[Any, str], Any]]] = ()) -> list[Path]:
    """Write timeseries CSV, summary JSON, effective parameters, figures and extra files of each result.

    With one result the files go straight into `out_dir`; with several, into `out_dir/<model>/`. This
    module draws nothing: the figures are made by the callables the caller passes (`twin.plots.run_figures()`
    for the run folder of `twin run`), each saved as PNG with `save_figure`.

    Args:
        out_dir: the run folder (created if missing).
        results: the `RunResult`s of `twin.api.run`.
        params: the parameters of the run, written when a result carries none of its own.
        figures: (file name, make(series, title) -> matplotlib Figure) per figure.

    Returns:
        The folder of each result.
    """
    out = Path(out_dir)
    written = []
    for res in results:
        d = out if len(results) == 1 else out / res.summary["model"]
        d.mkdir(parents=True, exist_ok=True)
        write_text(d / "timeseries.csv", res.timeseries.to_csv(index=False, float_format="%.6g"))
        write_text(d / "summary.json", to_json({**res.summary, "provenance": provenance(res.params or params)}) + "\n")
        write_params(d, res.params or params)
        title = f"{res.summary['model']} - {res.summary['cycle']} - final ratio {res.summary['final_ratio']:g}"
        for name, make in figures:
            save_figure(make(res.series, title), d / name)
        for name, writer in res.extras.get("files", {}).items():
            writer(d / name)
        written.append(d)
    return written


MOTOR_MAP_NAME = "motor_map.csv"
"""The copy of the motor loss map a run folder carries, so that its params.yaml reloads anywhere."""

_NAMED_FILES = (("motor", "map_file", "motor_map_path", MOTOR_MAP_NAME),
                ("stated", "figures_file", "study_figures_path", "study_figures.yaml"))
"""Every file a parameter set names (section, key, VehicleParams path property, name of the copy)."""


def write_params(folder: str | os.PathLike[str], params: Any) -> Path:
    """Write params.yaml and a copy of every file it names (motor map, study figures) into `folder`.

    The files are copied (the parameter file names them relative to itself), so `--params
    FOLDER/params.yaml` gives the identical parameters from any working folder, also after the folder
    was moved.
    """
    import yaml

    from twin.config import to_dict

    folder = Path(folder)
    raw = to_dict(params)
    for section, key, prop, name in _NAMED_FILES:
        if section not in raw or not hasattr(params, prop):
            continue
        raw[section][key] = name
        data = Path(getattr(params, prop)).read_bytes()
        atomic_write(folder / name, lambda tmp, data=data: Path(tmp).write_bytes(data))
    path = folder / "params.yaml"
    write_text(path, yaml.safe_dump(raw, sort_keys=False))
    return path


def find_trajectory(run_dir: str | os.PathLike[str]) -> Path:
    """The forward trajectory (trajectory.npz) of a run folder, also inside a `--model both` folder.

    Raises:
        TwinInputError: the folder holds no trajectory.
    """
    run_dir = Path(run_dir)
    direct = run_dir / "trajectory.npz"
    if direct.is_file():
        return direct
    nested = run_dir / "forward" / "trajectory.npz"
    if nested.is_file():  # `twin run --model both --out DIR` puts each model in its own folder
        return nested
    raise TwinInputError(f"'{run_dir}' has no trajectory.npz: save a forward run with its output folder there "
                         f"(`twin run` with {param('out')} {run_dir}) first")


TRAJECTORY_LOG_KEYS = ("time_s", "speed_ref_mps", "speed_mps", "gear", "motor_speed_rad_s", "motor_torque_nm",
                       "battery_soc", "battery_internal_power_w")
"""The forward run's time-series columns that `trajectory.npz` keeps beside the states (as log_<name>)."""


def save_trajectory(path: str | os.PathLike[str], traj: dict[str, Any], series: dict[str, Any]) -> None:
    """Write a forward run's `trajectory.npz` (atomically): the saved states (traj_time_s, qpos as float32,
    gear_events) and the log columns `render` overlays (log_*); `read_trajectory` reads it back."""
    import numpy as np

    keep = {k: series[k] for k in TRAJECTORY_LOG_KEYS}
    if "phase" in series:
        keep["phase"] = np.asarray(series["phase"], dtype=str)

    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, traj_time_s=traj["time_s"], qpos=traj["qpos"].astype(np.float32),
                                gear_events=traj["gear_events"], **{f"log_{k}": v for k, v in keep.items()})

    atomic_write(path, write)


def read_trajectory(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The arrays of a `trajectory.npz` written by `save_trajectory`, checked: traj_time_s (n+1,) and qpos
    (n+1, nq) finite, log_* as saved (phase as text).

    Raises:
        TwinInputError: the file is missing, unreadable or lacks traj_time_s / qpos.
    """
    import numpy as np

    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise TwinInputError(f"'{path}' does not exist") from None
    except Exception as exc:  # noqa: BLE001 - truncated or foreign file: zipfile, zlib, numpy format errors
        detail = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise TwinInputError(f"'{path}' is not a readable trajectory file ({detail})") from None
    for key in ("traj_time_s", "qpos"):
        if key not in data:
            raise TwinInputError(f"'{path}' has no '{key}' array (not a twin trajectory)")
    t, q = data["traj_time_s"], data["qpos"]
    for key, arr in (("traj_time_s", t), ("qpos", q)):
        if arr.dtype.kind not in "fiu" or not np.all(np.isfinite(arr)):
            raise TwinInputError(f"'{path}': '{key}' must hold finite numbers, got {arr.dtype} data")
    if q.ndim != 2 or q.shape[0] != t.shape[0] or t.shape[0] < 1:
        raise TwinInputError(f"'{path}': qpos {q.shape} does not match traj_time_s {t.shape}")
    if "log_phase" in data:
        data["log_phase"] = data["log_phase"].astype(str)
    return data


def read_summary(folder: str | os.PathLike[str]) -> dict[str, Any]:
    """summary.json of a result folder; {} when there is none.

    Raises:
        TwinInputError: the file is not readable JSON.
    """
    path = Path(folder) / "summary.json"
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise TwinInputError(f"'{path}' is not readable JSON ({exc})") from None
    if not isinstance(data, dict):
        raise TwinInputError(f"'{path}' must hold one JSON object (a run summary), got {type(data).__name__}")
    for key, types_, what in _SUMMARY_TYPES:  # the entries the readers use, so that a bad one is one line here
        node: Any = data
        for part in key.split("."):
            node = node.get(part) if isinstance(node, dict) else None
        if node is not None and (not isinstance(node, types_) or isinstance(node, bool)):
            raise TwinInputError(f"'{path}': '{key}' must be {what}, got {type(node).__name__} {node!r:.40}")
    return data


_SUMMARY_TYPES = (("model", str, "a text"), ("cycle", str, "a text"), ("final_ratio", (int, float), "a number"),
                  ("forward", dict, "an object"), ("forward.scene", str, "a text"),
                  ("forward.control_dt_s", (int, float), "a number"))


def load_run_params(folder: str | os.PathLike[str]):  # noqa: ANN201 - twin.config.VehicleParams
    """The effective parameters of a result folder (params.yaml).

    params.yaml names the motor map relative to itself (`write_params` copies it into the folder);
    folders written before the copy was made fall back to the shipped map.

    Raises:
        TwinInputError: no params.yaml, or one that is not a valid parameter set.
    """
    from twin.config import default_params_path, params_from_mapping, read_yaml

    folder = Path(folder)
    path = folder / "params.yaml"
    if not path.is_file():
        raise TwinInputError(f"'{folder}' has no params.yaml (the parameters of the run); a run folder gets it "
                             f"from `twin run` with {param('out')}")
    raw = read_yaml(path)
    params = params_from_mapping(raw, base_dir=folder.resolve())
    if not params.motor_map_path.is_file():
        params = params_from_mapping(raw, base_dir=default_params_path().resolve().parent)
    return params


def resolve_scene(recorded: str | None, folder: str | os.PathLike[str]) -> Path:
    """The scene file a summary records, looked up from the working folder, the run folder and the checkout.

    Raises:
        TwinInputError: no scene recorded, or the recorded one is not found.
    """
    folder = Path(folder)
    if not recorded:
        raise TwinInputError(f"'{folder}/summary.json' records no scene; pass {param('scene')}")
    from twin.resources import scene_path

    cand = Path(recorded)
    for base in (Path.cwd(), folder):
        if not cand.is_absolute() and (base / cand).is_file():
            return base / cand
    try:
        return scene_path(recorded)  # the working folder, then the shipped scenes (by name or relative path)
    except TwinInputError:
        pass
    raise TwinInputError(f"scene '{recorded}' recorded in '{folder}/summary.json' was not found; pass {param('scene')}")
