"""One rule for every output (claimed before work, refused when it exists without --force, complete or
absent, one writer at a time) and one line for every way the process can be stopped or its output lost."""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from twin.cli import main
from twin.errors import TwinInputError
from twin.io import claim_output, release_outputs

ROOT = Path(__file__).resolve().parents[2]


def cli(capsys, *argv):  # noqa: ANN001, ANN201
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _one_line(err: str, needle: str) -> None:
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("warning")]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert needle in lines[0], lines[0]


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".twin-"))


def _sub(*argv: str, **kw) -> subprocess.Popen:  # noqa: ANN003
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-m", "twin", *argv], cwd=kw.pop("cwd", ROOT), env=env,
                            stderr=subprocess.PIPE, text=True, **kw)


# ----------------------------------------------------------------------------------------------- the rule


@pytest.mark.parametrize("argv, flag", [
    (["run", "--model", "backward", "--cycle", "nedc", "--out", "{p}"], "--out"),
    (["sweep", "--fr", "4.3", "--cycle", "nedc", "--out", "{p}"], "--out"),
    (["steady", "--speeds", "50", "--fr", "4.3", "--out", "{p}"], "--out"),
    (["report", "--out", "{p}"], "--out"),
    (["compare", "--cycle", "nedc", "--out", "{p}"], "--out"),
    (["validate", str(ROOT / "models/van/examples/measured_nedc.csv"), "--out", "{p}"], "--out"),
    (["coastdown", str(ROOT / "models/van/examples/coastdown_dyno.csv"), "--out", "{p}"], "--out"),
    (["calibrate", str(ROOT / "models/van/examples/measured_nedc.csv"), "--fit", "vehicle.mass_kg", "--out", "{p}"],
     "--out"),
    (["dyno-setting", "--target", "150,2,0.45", "--out", "{p}"], "--out"),
    (["answer", "--model", "backward", "--out", "{p}"], "--out"),
    (["model", "--export", "{p}"], "--export"),
    (["examples", "--out", "{p}"], "--out"),
])
def test_every_command_refuses_an_existing_target_and_an_empty_path(capsys, tmp_path, argv, flag) -> None:  # noqa: ANN001
    target = tmp_path / ("earlier.xml" if argv[0] == "model" else "earlier")  # an MJCF file must end in .xml
    if argv[0] in ("report", "coastdown", "calibrate", "dyno-setting", "answer", "model"):  # one file
        target.write_text("<html>an earlier report</html>")
    else:
        target.mkdir()
        (target / "summary.json").write_text("{}")  # an earlier result
    code, out, err = cli(capsys, *[a.format(p=target) for a in argv])
    assert code == 2
    _one_line(err, "exists (pass --force")
    assert (target / "summary.json").read_text() == "{}" if target.is_dir() else target.read_text().startswith("<html>")
    code, out, err = cli(capsys, *[a.format(p="") for a in argv])
    assert code == 2
    _one_line(err, f"{flag} needs a path")


def test_force_replaces_a_run_folder_whole_and_never_a_foreign_folder(capsys, tmp_path) -> None:  # noqa: ANN001
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    (out / "trajectory.npz").write_text("stale forward trajectory")
    code, _, err = cli(capsys, "run", "--model", "backward", "--cycle", "nedc", "--out", str(out), "--force")
    assert code == 0, err
    assert not (out / "trajectory.npz").exists()  # nothing of the old run is mixed into the new one
    assert json.loads((out / "summary.json").read_text())["model"] == "backward"
    project = tmp_path / "project"
    project.mkdir()
    (project / "notes.txt").write_text("mine")
    code, _, err = cli(capsys, "sweep", "--fr", "4.3", "--cycle", "nedc", "--out", str(project), "--force")
    assert code == 2
    _one_line(err, "holds no results of the twin")
    assert (project / "notes.txt").read_text() == "mine"
    assert _leftovers(tmp_path) == []


@pytest.mark.parametrize("make_bad", ["below_file", "long_name"])
def test_an_unusable_out_is_refused_before_the_run(capsys, tmp_path, make_bad) -> None:  # noqa: ANN001
    if make_bad == "below_file":
        (tmp_path / "plain").write_text("x")
        out = tmp_path / "plain" / "run"
    else:
        out = tmp_path / ("r" * 300)
    t0 = time.perf_counter()
    code, _, err = cli(capsys, "run", "dyno", "--cycle", "wltc3b", "--out", str(out))
    assert code == 2
    _one_line(err, "cannot create this folder")
    assert time.perf_counter() - t0 < 5.0  # refused before the forward run (about 10 s), not after it


def test_an_interrupted_write_leaves_no_folder_and_no_temporary_files(capsys, tmp_path, monkeypatch) -> None:  # noqa: ANN001
    from twin import plots

    def stop(*a, **k):  # noqa: ANN002, ANN003, ANN202
        raise KeyboardInterrupt

    monkeypatch.setattr(plots, "soc_figure", stop)  # after timeseries.csv and summary.json were written
    out = tmp_path / "run"
    code, _, err = cli(capsys, "run", "--model", "backward", "--cycle", "nedc", "--out", str(out))
    assert code == 130
    _one_line(err, "interrupted")
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_a_second_writer_of_the_same_target_is_refused(tmp_path) -> None:  # noqa: ANN001
    out = tmp_path / "run"
    first = claim_output(out, flag="--out", folder=True)
    try:
        with pytest.raises(TwinInputError, match="being written by another twin process"):
            claim_output(out, flag="--out", folder=True)
    finally:
        release_outputs()
    assert _leftovers(tmp_path) == []
    claim_output(out, flag="--out", folder=True).release()  # free again once the first has finished
    assert first.committed is False


def test_two_processes_on_one_out_do_not_mix(tmp_path) -> None:  # noqa: ANN001
    out = tmp_path / "run"
    procs = [_sub("run", "--model", "backward", "--cycle", "wltc3b", "--fr", fr, "--out", str(out),
                  stdout=subprocess.DEVNULL) for fr in ("3.54", "4.3")]
    codes = [p.wait(timeout=120) for p in procs]
    assert sorted(codes) == [0, 2], codes  # the later one is refused (as busy, or as an existing folder)
    summary = json.loads((out / "summary.json").read_text())
    params = (out / "params.yaml").read_text()
    assert f"final_drive_ratio: {summary['final_ratio']}" in params  # both files come from one run
    assert _leftovers(tmp_path) == []


# ----------------------------------------------------------------------------------------------- stopping


def test_sigterm_is_one_line_exit_143_and_leaves_no_temporary_files(tmp_path) -> None:  # noqa: ANN001
    out = tmp_path / "run"
    long = tmp_path / "long.csv"  # 20 000 s: a forward run of minutes, still under way when SIGTERM comes
    long.write_text("time_s,speed_kmh\n" + "".join(f"{k},{30 if k > 5 else 5 * k}\n" for k in range(20001)))
    p = _sub("run", "dyno", "--cycle", str(long), "--out", str(out), stdout=subprocess.DEVNULL)
    time.sleep(4.0)  # imports done, the forward run under way
    p.send_signal(signal.SIGTERM)
    err = p.stderr.read()
    assert p.wait(timeout=60) == 143, err
    _one_line(err, "terminated")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.csv"]


def test_after_sigkill_the_next_writer_of_the_target_removes_the_leftovers(tmp_path) -> None:  # noqa: ANN001
    """SIGKILL runs no handler: the lock file and the temporary folder stay. The next writer of the same
    target (its lock held, the killed PID gone) removes them and says so in one warning line; a
    temporary of another target, or of a live process, is left alone."""
    out = tmp_path / "run"
    long = tmp_path / "long.csv"
    long.write_text("time_s,speed_kmh\n" + "".join(f"{k},{30 if k > 5 else 5 * k}\n" for k in range(20001)))
    p = _sub("run", "dyno", "--cycle", str(long), "--out", str(out), stdout=subprocess.DEVNULL)
    deadline = time.monotonic() + 30.0
    while not _leftovers(tmp_path) and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(0.5)
    p.kill()
    p.wait(timeout=30)
    p.stderr.close()
    left = _leftovers(tmp_path)
    assert any(n.startswith(".twin-tmp-") for n in left) and any(n.startswith(".twin-lock-") for n in left), left
    other = tmp_path / f".twin-tmp-{'0' * 16}-{os.getpid()}-keep"  # another target's, a live process's
    other.mkdir()
    again = subprocess.run([sys.executable, "-m", "twin", "run", "--model", "backward", "--cycle", "nedc",
                            "--out", str(out)], cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)},
                           capture_output=True, text=True, timeout=120)
    assert again.returncode == 0, again.stderr
    notes = [ln for ln in again.stderr.splitlines() if "interrupted twin process" in ln]
    assert len(notes) == 1 and notes[0].startswith("warning: --out"), again.stderr
    assert _leftovers(tmp_path) == [other.name]
    assert (out / "summary.json").is_file()


def test_a_closed_pipe_and_a_full_disk_are_one_line(tmp_path) -> None:  # noqa: ANN001
    r, w = os.pipe()
    os.close(r)  # the reader is gone before anything is written (`twin cycles | head -0`)
    p = _sub("cycles", stdout=w)
    os.close(w)
    err = p.stderr.read()
    assert p.wait(timeout=60) == 141, err
    _one_line(err, "output closed")
    with open("/dev/full", "w") as full:
        p = _sub("cycles", "--json", stdout=full)
        err = p.stderr.read()
        assert p.wait(timeout=60) == 1, err
    _one_line(err, "No space left on device")


def _commands() -> list[str]:
    from twin.cli.app import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sorted(sub.choices)


def test_a_standard_output_closed_at_start_is_exit_141_for_every_command(tmp_path) -> None:  # noqa: ANN001
    """`twin COMMAND >&-`: one line, exit 141, before any work (nothing written into the folder), for every
    command the parser has (a new command is covered by being registered). Each is given arguments it would
    otherwise run with (a backward run, `--out` into the folder where the command writes one)."""
    runnable = {"run": ["--model", "backward", "--cycle", "nedc", "--out", str(tmp_path / "o")],
                "cycles": [], "check": []}
    commands = _commands()
    assert len(commands) >= 12 and {"run", "cycles", "check"} <= set(commands)
    for name in commands:
        p = subprocess.Popen([sys.executable, "-c", "import os, sys; os.close(1); sys.argv[0] = 'twin'; "
                              "from twin.cli import main; sys.exit(main(sys.argv[1:]))", name,
                              *runnable.get(name, ["--help"])],
                             cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, stderr=subprocess.PIPE, text=True)
        err = p.stderr.read()
        assert p.wait(timeout=60) == 141, (name, err)
        _one_line(err, "standard output is closed")
    assert list(tmp_path.iterdir()) == []
    shell = subprocess.run(f"'{sys.executable}' -m twin cycles >&-", shell=True, cwd=ROOT, capture_output=True,
                           text=True, env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=60)
    assert shell.returncode == 141, shell.stderr  # the shell's own form: Python starts with sys.stdout None
    _one_line(shell.stderr, "standard output is closed")


# ----------------------------------------------------------------------------------------------- saved runs


def test_a_saved_params_file_reloads_to_the_identical_run(capsys, tmp_path, monkeypatch) -> None:  # noqa: ANN001
    first = tmp_path / "first"
    code, _, err = cli(capsys, "run", "--model", "backward", "--cycle", "wltc3b", "--fr", "3.54",
                       "--set", "vehicle.mass_kg=1500", "--out", str(first))
    assert code == 0, err
    moved = tmp_path / "elsewhere" / "kept"
    moved.parent.mkdir()
    first.rename(moved)  # the folder is self-contained: moved, and reloaded from another working folder
    monkeypatch.chdir(tmp_path / "elsewhere")
    code, _, err = cli(capsys, "run", "--model", "backward", "--cycle", "wltc3b", "--params", "kept/params.yaml",
                       "--out", "again")
    assert code == 0, err
    a, b = (json.loads((d / "summary.json").read_text()) for d in (moved, tmp_path / "elsewhere" / "again"))
    a.pop("runtime_s"), b.pop("runtime_s")
    pa, pb = a.pop("provenance"), b.pop("provenance")  # where and when each was made: their own
    assert pa["command"] != pb["command"] and pa["twin_version"] == pb["twin_version"]
    assert a == b and a["final_ratio"] == 3.54
    assert (moved / "timeseries.csv").read_bytes() == (tmp_path / "elsewhere" / "again" / "timeseries.csv").read_bytes()
    assert (moved / "params.yaml").read_text() == (tmp_path / "elsewhere" / "again" / "params.yaml").read_text()
    code, out, err = cli(capsys, "check", "--params", "kept/params.yaml", "--json")  # every named file travelled
    assert code == 0, err


def test_scenes_are_named_and_paths_still_work(capsys, tmp_path, monkeypatch) -> None:  # noqa: ANN001
    from twin.resources import scene_path

    monkeypatch.chdir(tmp_path)
    assert scene_path("dyno").read_bytes() == (ROOT / "scenes" / "dyno.xml").read_bytes()
    assert scene_path(ROOT / "scenes" / "road.xml") == ROOT / "scenes" / "road.xml"
    (tmp_path / "dyno").write_text("<mujoco/>")  # an existing file wins over the name
    assert scene_path("dyno") == Path("dyno")
    with pytest.raises(TwinInputError, match="names: dyno, road"):
        scene_path("garage")
    code, out, err = cli(capsys, "run", "--model", "backward", "--cycle", "nedc", "--json")  # no scene needed
    assert code == 0, err
    assert json.loads(out)["model"] == "backward"


def test_a_full_disk_while_writing_a_folder_is_one_line_and_leaves_nothing(capsys, tmp_path, monkeypatch) -> None:  # noqa: ANN001
    import errno

    from twin import plots

    def full(*a, **k):  # noqa: ANN002, ANN003, ANN202
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "x.png"))

    monkeypatch.setattr(plots, "power_figure", full)
    out = tmp_path / "run"
    code, _, err = cli(capsys, "run", "--model", "backward", "--cycle", "nedc", "--out", str(out))
    assert code == 1
    _one_line(err, "No space left on device")
    assert list(tmp_path.iterdir()) == []
