"""Every documented example runs (issue 18, item 2).

What is run, in this order, in one folder that stands for a user's clone (a copy of `models/` and `scenes/`,
so that the examples' paths `models/van/...` and `scenes/...` resolve as they do from the repository's root):

1. every `twin ...` line of the fenced code blocks of README.md, then of docs/*.md (by name), a line ending in
   a backslash continued by the next; the other lines of those blocks (the set-up, benchmark recipes) are
   counted as not run, with the reason;
2. every ```python block of README.md, as a script;
3. every example of every `twin COMMAND --help`, parsed from the help text itself (the lines under
   "example:" or "examples:", see `twin.cli.common.examples`), in the order `twin --help` lists the commands.

A command that an earlier one already ran word for word (comments aside) is not run again: its outputs are
there, as they would be for a user working through the pages in one clone. Each runs in bash (redirections
as typed) with a time limit; it must exit with status 0. Videos are made at a draft size: every command with
`--video` gets `--size 480x270 --fps 1` (documented options; the smallest size that keeps the overlays) put in
front of its own options, so that a size the example gives itself still wins; nothing else is changed. On a
machine where no OpenGL context can be made the video examples are skipped with that reason (as the render tests
are); nothing else is skipped. The counts are printed at the end of the session (tests/conftest.py) and checked below.

Every example of `--help` is a single command of at most `HELP_WIDTH` columns per line, so that it copies
and pastes unwrapped; every command has at least one.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from twin.cli import main

ROOT = Path(__file__).resolve().parents[2]
TIME_LIMIT_S = 300
"""Per example. The slowest, `twin report`, took 101 s on the shared 2-core machine at a load average of 12."""
HELP_WIDTH = 100
VIDEO_DRAFT = "--size 480x270 --fps 1"
SETUP_WORDS = ("python3 -m venv", "python -m pytest", "pip install")


@dataclass(frozen=True)
class Example:
    source: str  # "README.md:24", "docs/CLI.md:80", "twin run --help"
    kind: str  # "shell" or "python"
    text: str

    @property
    def id(self) -> str:
        first = self.text.strip().splitlines()[0]
        return f"{self.source} {first[:60].rstrip()}"


def _blocks(path: Path) -> list[tuple[int, str, list[str]]]:
    """Fenced code blocks of a Markdown file: (line of the fence, language, lines)."""
    out, lang, start, lines = [], None, 0, []
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        fence = re.match(r"^\s*```(\w*)\s*$", line)
        if fence and lang is None:
            lang, start, lines = fence.group(1) or "text", n, []
        elif fence:
            out.append((start, lang, lines))
            lang = None
        elif lang is not None:
            lines.append(line)
    return out


def _joined(lines: list[str]) -> list[tuple[int, str]]:
    """Lines with their backslash continuations joined: (index of the first, text)."""
    out, buf, first = [], "", 0
    for i, line in enumerate(lines):
        if not buf:
            first = i
        if line.rstrip().endswith("\\"):
            buf += line.rstrip()[:-1].rstrip() + " "
            continue
        out.append((first, (buf + line.strip()).strip()))
        buf = ""
    if buf:
        out.append((first, buf.strip()))
    return out


NOT_RUN: list[tuple[str, str, str]] = []  # (source, line, reason)


def doc_examples() -> list[Example]:
    pages = [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))
    shell, python = [], []
    for page in pages:
        rel = page.relative_to(ROOT).as_posix()
        for start, lang, lines in _blocks(page):
            if lang == "python":
                if page.name == "README.md":
                    python.append(Example(f"{rel}:{start}", "python", "\n".join(lines)))
                continue
            if lang not in ("bash", "sh", "shell", "console", "text"):
                continue
            for i, text in _joined(lines):
                if not text or text.startswith("#"):
                    continue
                where = f"{rel}:{start + 1 + i}"
                if text.startswith("twin "):
                    shell.append(Example(where, "shell", text))
                elif lang == "text":
                    continue  # an untagged block: its other lines are no commands (a file tree, output)
                elif any(w in text for w in SETUP_WORDS):
                    NOT_RUN.append((where, text, "the set-up: the test runs inside it"))
                else:
                    NOT_RUN.append((where, text, "not a twin command (a recipe for another machine or tool)"))
    return shell + python


def _help_text(argv: list[str]) -> str:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), pytest.raises(SystemExit):
        main([*argv, "--help"])
    return buf.getvalue()


def help_commands() -> list[str]:
    """The commands `twin --help` lists, in its order."""
    text = _help_text([])
    block = text.split("positional arguments:", 1)[1].split("options:", 1)[0]
    return [m.group(1) for m in re.finditer(r"^ {4}([a-z][a-z-]*)(?: |$)", block, flags=re.M)]


EXAMPLES_HEAD = re.compile(r"^examples?( \(.*\))?:(?: (twin .*))?$")


def help_examples_of(text: str) -> list[str]:
    """The examples under "example(s) [(note)]:" of one --help text, continuations joined."""
    lines = text.splitlines()
    heads = [(i, m) for i, line in enumerate(lines) if (m := EXAMPLES_HEAD.match(line))]
    if not heads:
        return []
    i, m = heads[0]
    body = ["  " + m.group(2)] if m.group(2) else []  # "example: twin ..." on the heading's line
    for line in lines[i + 1:]:
        if not line.startswith("  "):
            break
        body.append(line)
    return [t for _, t in _joined(body) if t]


def help_examples() -> list[Example]:
    out = []
    for cmd in help_commands():
        for text in help_examples_of(_help_text([cmd])):
            out.append(Example(f"twin {cmd} --help", "shell", text))
    return out


DOC_EXAMPLES = doc_examples()
HELP_EXAMPLES = help_examples()
ALL = DOC_EXAMPLES + HELP_EXAMPLES
COUNTS = {"run": {}, "reused": {}, "failed": {}, "skipped": {}}


def _group(ex: Example) -> str:
    if ex.source.startswith("twin "):
        return "--help"
    return "README.md" if ex.source.startswith("README.md") else "docs"


def _key(text: str) -> str:
    """A command word for word, its comment left out."""
    try:
        return " ".join(shlex.split(text, comments=True))
    except ValueError:
        return text


def _with_video_draft(text: str) -> str:
    if "--video" not in text.split():
        return text
    words = text.split(" ", 2)  # "twin", the command, the rest
    return " ".join(words[:2] + [VIDEO_DRAFT] + words[2:])


@pytest.fixture(scope="session")
def clone(tmp_path_factory) -> dict:
    """A user's folder: the clone's model and scene files, and what the examples ran so far."""
    d = tmp_path_factory.mktemp("clone")
    for name in ("models", "scenes"):
        shutil.copytree(ROOT / name, d / name, ignore=shutil.ignore_patterns("__pycache__"))
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env["MPLBACKEND"] = "Agg"
    env.pop("COLUMNS", None)
    return {"dir": d, "env": env, "done": {}}


def _serves(ex: Example) -> bool:
    """The example starts a server that runs until stopped (`twin view`)."""
    return ex.kind == "shell" and ex.text.split()[:2] == ["twin", "view"]


def _run_server(ex: Example, clone: dict) -> subprocess.CompletedProcess:
    """A server example as a user runs it: start it, wait for its 'serving ... on http://HOST:PORT/' line, fetch
    the page (HTTP 200), stop it with Ctrl-C (SIGINT) and expect exit 130 with the port closed."""
    import re
    import signal
    import socket
    import threading
    import urllib.request

    p = subprocess.Popen(["bash", "-c", "exec " + ex.text], cwd=clone["dir"], env=clone["env"], text=True,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    lines: list[str] = []
    ready = threading.Event()

    def read() -> None:
        for line in p.stdout:
            lines.append(line)
            if re.search(r"serving .* on http://", line):
                ready.set()
        ready.set()

    threading.Thread(target=read, daemon=True).start()
    try:
        ready.wait(TIME_LIMIT_S)
        m = next((re.search(r"http://([^/:]+):(\d+)/", ln) for ln in lines if "serving" in ln), None)
        if m is None or p.poll() is not None:
            p.kill()
            out, err = p.communicate(timeout=30)
            return subprocess.CompletedProcess(p.args, p.returncode if p.returncode else 1, "".join(lines), err)
        with urllib.request.urlopen(f"http://127.0.0.1:{m.group(2)}/", timeout=60) as r:
            status = r.status
        p.send_signal(signal.SIGINT)
        rc = p.wait(timeout=60)
        err = p.stderr.read()
        with socket.socket() as sock:
            closed = sock.connect_ex(("127.0.0.1", int(m.group(2)))) != 0
        ok = status == 200 and rc == 130 and closed
        return subprocess.CompletedProcess(p.args, 0 if ok else 1, "".join(lines),
                                           err + ("" if ok else f"\npage {status}, exit {rc}, port closed {closed}"))
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(timeout=30)


def _run(ex: Example, clone: dict) -> subprocess.CompletedProcess:
    if _serves(ex):
        return _run_server(ex, clone)
    if ex.kind == "python":
        argv = [sys.executable, "-c", ex.text]
    else:
        argv = ["bash", "-c", _with_video_draft(ex.text)]
    return subprocess.run(argv, cwd=clone["dir"], env=clone["env"], capture_output=True, text=True,
                          timeout=TIME_LIMIT_S)


def _draws(ex: Example) -> bool:
    """The example renders a video (it needs an OpenGL context)."""
    words = ex.text.split()
    return ex.kind == "shell" and ("--video" in words or words[:2] == ["twin", "render"])


_GL: dict = {}


def _gl_status() -> tuple[bool, str]:
    """Whether an OpenGL context can be made, probed once in a fresh process (as tests/integration/test_render.py
    does in its own): without one, the video examples are skipped with the probe's reason, never silently."""
    if not _GL:
        probe = subprocess.run([sys.executable, "-c", "from twin import render; ok, why = render.gl_status(); "
                                "print(int(ok)); print(why)"], capture_output=True, text=True, timeout=120)
        out = probe.stdout.splitlines()
        _GL["status"] = (bool(out) and out[0] == "1", " ".join(out[1:]) or probe.stderr.strip()[-300:])
    return _GL["status"]


@pytest.mark.parametrize("ex", ALL, ids=[e.id for e in ALL])
def test_documented_example_runs(ex: Example, clone: dict) -> None:
    group = _group(ex)
    key = (ex.kind, _key(ex.text))
    if _draws(ex):
        ok, why = _gl_status()
        if not ok:
            COUNTS["skipped"][group] = COUNTS["skipped"].get(group, 0) + 1
            pytest.skip(f"no OpenGL context: {why}")
    if key in clone["done"]:
        first = clone["done"][key]
        COUNTS["reused"][group] = COUNTS["reused"].get(group, 0) + 1
        assert first["rc"] == 0, f"{ex.source}: the same command failed at {first['source']}"
        return
    try:
        res = _run(ex, clone)
    except subprocess.TimeoutExpired:
        clone["done"][key] = {"rc": None, "source": ex.source}
        COUNTS["failed"][group] = COUNTS["failed"].get(group, 0) + 1
        pytest.fail(f"{ex.source}: `{ex.text}` ran past {TIME_LIMIT_S} s")
    clone["done"][key] = {"rc": res.returncode, "source": ex.source}
    bucket = "run" if res.returncode == 0 else "failed"
    COUNTS[bucket][group] = COUNTS[bucket].get(group, 0) + 1
    hint = (" (an earlier example wrote this target: give one of them another name)"
            if res.returncode == 2 and "exists" in res.stderr else "")
    assert res.returncode == 0, (f"{ex.source}: `{ex.text}` exited with {res.returncode}{hint}\n"
                                 f"stderr: {res.stderr[-2000:]}\nstdout: {res.stdout[-1000:]}")


def test_every_command_has_help_examples_that_fit() -> None:
    """Each command's --help has examples; each line of them fits in HELP_WIDTH columns."""
    cmds = help_commands()
    assert len(cmds) >= 15, cmds
    for cmd in cmds:
        text = _help_text([cmd])
        exs = help_examples_of(text)
        assert exs, f"twin {cmd} --help has no examples"
        assert all(e.startswith(f"twin {cmd} ") or e == f"twin {cmd}" for e in exs), (cmd, exs)
        i = next(i for i, line in enumerate(text.splitlines()) if EXAMPLES_HEAD.match(line))
        for line in text.splitlines()[i:]:
            assert len(line) <= HELP_WIDTH, f"twin {cmd} --help: {len(line)} columns: {line}"


def test_the_examples_were_counted() -> None:
    """What was collected: the README's commands and Python snippet, the pages', every command's --help."""
    readme = [e for e in DOC_EXAMPLES if e.source.startswith("README.md")]
    assert sum(e.kind == "shell" for e in readme) >= 15
    assert sum(e.kind == "python" for e in readme) >= 1
    assert sum(e.source.startswith("docs/") for e in DOC_EXAMPLES) >= 8
    assert len(HELP_EXAMPLES) >= len(help_commands())
    # the set-up lines are the only README lines not run
    assert all("README.md" not in s or "set-up" in why for s, _, why in NOT_RUN), NOT_RUN


def summary_lines() -> list[str]:
    """For the end of the session (tests/conftest.py)."""
    if not any(COUNTS[b] for b in COUNTS):
        return []
    lines = []
    for group in ("README.md", "docs", "--help"):
        n_all = sum(_group(e) == group for e in ALL)
        lines.append(f"  {group}: {n_all} examples, {COUNTS['run'].get(group, 0)} run, "
                     f"{COUNTS['reused'].get(group, 0)} the same as one run before, "
                     f"{COUNTS['failed'].get(group, 0)} failed"
                     + (f", {COUNTS['skipped'][group]} skipped (no OpenGL context)" if COUNTS["skipped"].get(group) else ""))
    lines.append(f"  videos at a draft size: {VIDEO_DRAFT} added to every command with --video")
    for where, text, why in NOT_RUN:
        lines.append(f"  not run: {where} `{text[:70]}` ({why})")
    return lines
