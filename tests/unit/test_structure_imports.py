"""The package's structure, read from the source with `ast` (nothing is imported):

- no import cycle between modules of `twin` and `controllers`;
- the forward model's modules never import the backward model's, and vice versa;
- no hand-written km/h factor (3.6 or 12.96 in a product or quotient) outside twin/units.py;
- no import circle even through type-hint imports; no `isinstance` on a gear strategy outside twin/gears/;
  the forward model's step loop (and `run_forward`) under 80 lines.

Imports inside functions count (they run too, only later), except those under `if TYPE_CHECKING:`.
An import names the module it loads: `from twin import io` is an edge to `twin.io`, `from twin.io import
to_json` an edge to `twin.io`. The implicit import of parent packages (`twin/__init__.py` runs before any
`twin.x`) is left out: a package re-exporting its submodules is not a cycle.
"""

from __future__ import annotations

import ast
import importlib
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("twin", "controllers")
UNITS_FILE = "twin/units.py"
KPH_FACTORS = (3.6, 12.96)  # m/s <-> km/h and its square


def _module_files() -> dict[str, Path]:
    """Dotted module name -> source file, for every module of the packages."""
    mods = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(f.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join(parts)] = f
    return mods


MODULES = _module_files()


def _is_type_checking_block(node: ast.AST) -> bool:
    test = getattr(node, "test", None)
    return isinstance(node, ast.If) and (
        (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
        or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"))


def _runtime_nodes(tree: ast.AST, type_checking: bool = False) -> Iterator[ast.AST]:
    """Every node of the tree except the bodies of `if TYPE_CHECKING:` blocks (with them: `type_checking`)."""
    stack = [tree]
    while stack:
        node = stack.pop()
        yield node
        if _is_type_checking_block(node) and not type_checking:
            stack.extend(node.orelse)
            continue
        stack.extend(ast.iter_child_nodes(node))


def _known(name: str) -> str | None:
    """The longest prefix of a dotted name that is one of our modules (None for third-party modules)."""
    while name:
        if name in MODULES:
            return name
        name = name.rpartition(".")[0]
    return None


def imports_of(module: str, source: str, type_checking: bool = False) -> set[str]:
    """The modules of the packages that `module` (given by its source) imports (`type_checking`: also those
    under `if TYPE_CHECKING:`)."""
    is_pkg = MODULES[module].name == "__init__.py"
    package = module if is_pkg else module.rpartition(".")[0]
    found: set[str] = set()
    for node in _runtime_nodes(ast.parse(source), type_checking):
        if isinstance(node, ast.Import):
            found.update(m for m in (_known(a.name) for a in node.names) if m)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                m = sub if sub in MODULES else _known(target)
                if m:
                    found.add(m)
    found.discard(module)
    return found


def import_graph() -> dict[str, set[str]]:
    """Module -> the modules of the packages it imports."""
    return {m: imports_of(m, f.read_text(encoding="utf-8")) for m, f in MODULES.items()}


def circular_groups(graph: dict[str, set[str]]) -> list[set[str]]:
    """The strongly connected groups of more than one module: each module of a group reaches every other (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups: list[set[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.add(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(group)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return groups


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle (as a closed path a -> ... -> a) per circular group of modules."""
    return [_closed_path(graph, g) for g in circular_groups(graph)]


def _closed_path(graph: dict[str, set[str]], group: set[str]) -> list[str]:
    """A shortest cycle through the first module of a strongly connected group (breadth-first)."""
    start = min(group)
    prev: dict[str, str] = {}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph[v] & group):
                if w == start:
                    chain = [v]
                    while chain[-1] != start:
                        chain.append(prev[chain[-1]])
                    return [*reversed(chain), start]
                if w not in prev:
                    prev[w] = v
                    nxt.append(w)
        frontier = nxt
    raise AssertionError(f"no cycle through {start}")  # a strongly connected group always has one


def _in_model(module: str, model: str) -> bool:
    """Whether a module belongs to a model: twin.<model>, twin.<model>.*, twin.<model>_*."""
    stem = f"twin.{model}"
    return module == stem or module.startswith((stem + ".", stem + "_"))


def _model_violations(importer: str, imported: str) -> list[str]:
    graph = import_graph()
    return sorted(f"{m} imports {dep}" for m, deps in graph.items() if _in_model(m, importer)
                  for dep in deps if _in_model(dep, imported))


# ----------------------------------------------------------------------------------------------- the walker itself


def test_walker_resolves_every_import_form() -> None:
    """Absolute, relative, `from pkg import module` (else the package), function-level; third-party modules and
    `if TYPE_CHECKING:` imports left out."""
    source = (
        "import os\nimport numpy as np\nimport twin.units\nfrom twin import io, __version__\nfrom twin.config import load_vehicle\n"
        "from . import braking\nfrom .. import errors\nfrom .driveline import gear_ratio\n"
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from twin.backward import RunResult\n"
        "def f():\n    from twin.cycles import load_cycle\n    return load_cycle\n")
    assert imports_of("twin.physics.road_load", source) == {
        "twin.units", "twin.io", "twin", "twin.config", "twin.physics.braking", "twin.errors",
        "twin.physics.driveline", "twin.cycles"}


def test_cycle_finder_names_the_cycle() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"e"}}
    assert find_cycles(graph) == [["a", "b", "c", "a"]]
    assert find_cycles({"a": {"b"}, "b": set()}) == []


def test_the_walker_sees_the_cli_and_the_models() -> None:
    """Guards against a walker that finds nothing (and so could never fail)."""
    graph = import_graph()
    assert {"twin.cli.common", "twin.cli.run"} <= graph["twin.cli.app"]
    assert "twin.physics.road_load" in graph["twin.backward.model"]
    assert "twin.forward.sim" in graph["twin.forward.model"]


# ----------------------------------------------------------------------------------------------- the package


def test_no_import_cycles() -> None:
    graph = import_graph()
    groups = circular_groups(graph)
    assert not groups, "import cycles: " + "; ".join(
        f"{' -> '.join(_closed_path(graph, g))} (circle of {', '.join(sorted(g))})" for g in groups)


def test_forward_model_does_not_import_the_backward_model() -> None:
    bad = _model_violations("forward", "backward")
    assert not bad, "; ".join(bad)


def test_backward_model_does_not_import_the_forward_model() -> None:
    bad = _model_violations("backward", "forward")
    assert not bad, "; ".join(bad)


# ----------------------------------------------------------------------------------------------- km/h factors


def _number(node: ast.AST) -> float | None:
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        node = node.operand
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
        return float(node.value)
    return None


def kph_factors(source: str) -> list[int]:
    """Line numbers where 3.6 or 12.96 multiplies or divides something (`x * 3.6`, `x / 12.96`, `x /= 3.6`)."""
    lines = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Mult, ast.Div)):
            operands = (node.left, node.right)
        elif isinstance(node, ast.AugAssign) and isinstance(node.op, (ast.Mult, ast.Div)):
            operands = (node.value,)
        else:
            continue
        if any(_number(o) in KPH_FACTORS for o in operands):
            lines.append(node.lineno)
    return sorted(lines)


def test_kph_factor_finder() -> None:
    src = "a = v * 3.6\nb = v / 12.96\nc = 3.6\nd = f(height=3.6)\nv /= 3.6\ne = 2 * 3.5\ng = -3.6 * v\n"
    assert kph_factors(src) == [1, 2, 5, 7]


_KPH_FILES = [f.relative_to(ROOT).as_posix() for f in MODULES.values() if f.relative_to(ROOT).as_posix() != UNITS_FILE]
_KPH_KNOWN: dict[str, str] = {}  # file -> reason, for a known violation marked xfail(strict=True)


@pytest.mark.parametrize("path", [
    pytest.param(p, marks=pytest.mark.xfail(strict=True, reason=_KPH_KNOWN[p])) if p in _KPH_KNOWN else p
    for p in sorted(_KPH_FILES)])
def test_no_hand_written_kph_factor(path: str) -> None:
    """km/h conversions go through twin.units (MPS_TO_KPH, KPH_TO_MPS)."""
    lines = kph_factors((ROOT / path).read_text(encoding="utf-8"))
    assert not lines, f"{path}: km/h factor written by hand on line(s) {lines}; use twin.units"


def test_regen_fade_is_one_equation_for_floats_and_arrays() -> None:
    """The forward loop's float path of the regeneration fade equals the array kernel element by element
    over the whole speed range (and the hand-computed mid-point: half way between 3 and 10 km/h -> 0.5)."""
    import numpy as np

    from twin.config import load_vehicle
    from twin.physics.braking import regen_fade
    from twin.units import KPH_TO_MPS

    b = load_vehicle().braking
    v = np.linspace(0.0, 20.0, 2001) * KPH_TO_MPS
    arr = regen_fade(v, b)
    assert [regen_fade(float(x), b) for x in v] == arr.tolist()
    mid = 0.5 * (b.regen_fade_start_kph + b.regen_fade_end_kph) * KPH_TO_MPS
    assert regen_fade(mid, b) == pytest.approx(0.5, abs=1e-12)


# ----------------------------------------------------------------------------------------------- issue 19: layers


def test_no_import_cycles_even_through_type_hints() -> None:
    """Not even the imports made for type hints alone (`if TYPE_CHECKING:`) close a circle: the prescribed gear
    tables are the cycles' data (`twin.cycles.prescribed`), and `twin.gears` reads them, not the reverse."""
    graph = {m: imports_of(m, f.read_text(encoding="utf-8"), type_checking=True) for m, f in MODULES.items()}
    groups = circular_groups(graph)
    assert not groups, "import cycles: " + "; ".join(" -> ".join(_closed_path(graph, g)) for g in groups)
    assert "twin.cycles.prescribed" in graph["twin.gears.strategy"]  # the walker sees the edge that replaced the circle
    assert not any(m.startswith("twin.gears") for dep in ("twin.cycles", "twin.cycles.traces", "twin.cycles.registry")
                   for m in graph[dep])


STRATEGY_CLASSES = ("GearStrategy", "Prescribed", "Fixed", "Schedule", "Optimal")


def strategy_isinstance_lines(source: str) -> list[int]:
    """Line numbers of `isinstance(x, C)` where C (or a member of a tuple C) names a gear strategy class, bare
    (`Prescribed`) or through a module (`gearlib.Prescribed`)."""
    def names(node: ast.AST) -> list[str]:
        if isinstance(node, ast.Tuple):
            return [n for e in node.elts for n in names(e)]
        if isinstance(node, ast.Name):
            return [node.id]
        if isinstance(node, ast.Attribute):
            return [node.attr]
        return []

    return sorted(node.lineno for node in ast.walk(ast.parse(source))
                  if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "isinstance"
                  and len(node.args) == 2 and any(n in STRATEGY_CLASSES for n in names(node.args[1])))


def test_strategy_isinstance_finder() -> None:
    src = ("isinstance(s, gearlib.Prescribed)\nisinstance(s, (int, Fixed))\nisinstance(s, float)\n"
           "isinstance(s, gears.strategy.Optimal)\nisinstance(s, GearStrategy)\n")
    assert strategy_isinstance_lines(src) == [1, 2, 4, 5]


def test_no_isinstance_of_a_gear_strategy_outside_the_gears_package() -> None:
    """A strategy answers for itself what the models ask (`twin.gears.strategy.GearStrategy`); a model that
    asks which strategy it has would grow a branch per strategy and per vehicle."""
    bad = {m: lines for m, f in MODULES.items() if not m.startswith("twin.gears")
           for lines in [strategy_isinstance_lines(f.read_text(encoding="utf-8"))] if lines}
    assert not bad, f"isinstance on a gear strategy outside twin/gears/: {bad}"


STEP_LOOP_MAX_LINES = 80


def _functions(path: Path) -> dict[str, ast.FunctionDef]:
    return {n.name: n for n in ast.walk(ast.parse(path.read_text(encoding="utf-8"))) if isinstance(n, ast.FunctionDef)}


def test_the_forward_step_loop_is_short() -> None:
    """`run_forward` and the function that holds the control-step loop (the one whose `for` loop applies the
    loads) each stay under 80 lines: the relations live in twin.powertrain and twin.physics, not in the loop."""
    funcs = _functions(ROOT / "twin" / "forward" / "model.py")
    loops = [name for name, f in funcs.items()
             if any(isinstance(n, ast.For) and any(isinstance(c, ast.Call) and isinstance(c.func, ast.Name)
                                                   and c.func.id == "apply_loads" for c in ast.walk(n))
                    for n in ast.walk(f))]
    assert loops, "no function of twin/forward/model.py holds a step loop that applies the loads"
    for name in {"run_forward", *loops}:
        f = funcs[name]
        length = f.end_lineno - f.lineno + 1
        assert length < STEP_LOOP_MAX_LINES, f"{name} has {length} lines (limit {STEP_LOOP_MAX_LINES})"


# ----------------------------------------------------------------------------------------------- the layers
# docs/ARCHITECTURE.md draws these layers; each may import the layers listed for it (and itself), nothing
# above. The package `twin` itself is base: it imports nothing when loaded (its names are lazy), so any module
# may read `twin.__version__`. The models may import one module of the lab, `twin.lab.metrics` (the drive-quality indices of the
# trace they log), which imports the base layer only.

LAYERS: dict[str, tuple[str, ...]] = {  # layer -> the modules (or packages, with every submodule) in it
    "base": ("twin", "twin.errors", "twin.units", "twin.limits", "twin.names", "twin.resources", "twin.progress"),
    "data": ("twin.config", "twin.cycles", "twin.gears"),
    "physics": ("twin.physics", "controllers"),
    "shared": ("twin.components", "twin.powertrain", "twin.results", "twin.io", "twin.executor"),
    "models": ("twin.backward", "twin.forward"),
    "runs": ("twin.runs",),
    "lab": ("twin.lab",),
    "plots": ("twin.plots",),
    "studies": ("twin.studies",),
    "output": ("twin.render", "twin.report", "twin.view", "twin.export"),
    "front": ("twin.__main__", "twin.api", "twin.cli"),
}
MAY_IMPORT: dict[str, set[str]] = {
    "base": {"base"},
    "data": {"base", "data"},
    "physics": {"base", "data", "physics"},
    "shared": {"base", "data", "physics", "shared"},
    "models": {"base", "data", "physics", "shared", "models"},
    "runs": {"base", "data", "shared", "models", "runs"},
    "lab": {"base", "data", "physics", "shared", "models", "runs", "lab"},
    "plots": {"base", "plots"},
    "studies": {"base", "data", "physics", "shared", "models", "runs", "lab", "plots", "studies"},
    "output": {"base", "data", "physics", "shared", "models", "lab", "plots", "output"},
    "front": set(LAYERS),
}
LEAF_OF_THE_LAB = "twin.lab.metrics"  # the results, the models and the video overlay may import it; it imports base only


def layer_of(module: str) -> str:
    """The layer of a module: the layer naming the longest prefix of its dotted name (the root package
    `twin` names itself only, so that a new top-level module must be placed in a layer)."""
    best, length = None, -1
    for layer, prefixes in LAYERS.items():
        for p in prefixes:
            below = module.startswith(p + ".") and p not in PACKAGES[:1]
            if (module == p or below) and len(p) > length:
                best, length = layer, len(p)
    if best is None:
        raise AssertionError(f"{module} is in no layer of LAYERS (add it, and to docs/ARCHITECTURE.md)")
    return best


def layer_violations(graph: dict[str, set[str]]) -> list[str]:
    bad = []
    for m, deps in sorted(graph.items()):
        lm = layer_of(m)
        for d in sorted(deps):
            ld = layer_of(d)
            if ld in MAY_IMPORT[lm]:
                continue
            if d == LEAF_OF_THE_LAB and lm in ("shared", "models", "output"):
                continue
            bad.append(f"{m} ({lm}) imports {d} ({ld})")
    return bad


def test_layer_rules_catch_an_upward_import() -> None:
    graph = {"twin.io": {"twin.plots"}, "twin.physics.motor": {"twin.config"}, "twin.forward.model": {
        "twin.lab.metrics", "twin.lab.validation"}, "twin.lab.metrics": {"twin.units"}}
    assert layer_violations(graph) == ["twin.forward.model (models) imports twin.lab.validation (lab)",
                                       "twin.io (shared) imports twin.plots (plots)"]


def test_every_module_is_in_a_layer() -> None:
    for m in MODULES:
        layer_of(m)


def test_each_layer_imports_only_what_it_may() -> None:
    bad = layer_violations(import_graph())
    assert not bad, "imports against docs/ARCHITECTURE.md: " + "; ".join(bad)


def test_the_lab_leaf_imports_the_base_only() -> None:
    deps = import_graph()[LEAF_OF_THE_LAB]
    assert deps and all(layer_of(d) == "base" for d in deps), deps


def test_the_architecture_doc_names_every_layer() -> None:
    text = (ROOT / "docs" / "ARCHITECTURE.md").read_text(encoding="utf-8")
    for layer, prefixes in LAYERS.items():
        assert f"**{layer}**" in text, f"docs/ARCHITECTURE.md does not describe the layer {layer}"
        for p in prefixes:
            assert f"`{p}`" in text, f"docs/ARCHITECTURE.md does not name {p} (layer {layer})"


def test_importing_twin_loads_nothing_heavy() -> None:
    """`import twin` resolves its names lazily: no numpy, no submodule of twin, until one is used."""
    import subprocess
    import sys

    code = ("import sys, twin; print(sorted(m for m in sys.modules if m.startswith(('numpy', 'mujoco', 'twin.'))));"
            "twin.load_vehicle; print('twin.config' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT,
                         timeout=120).stdout.split("\n")
    assert out[0] == "[]" and out[1] == "True", out


# ----------------------------------------------------------------------------------------------- error texts

_FLAG = __import__("re").compile(r"(?<![\w-])--[a-z]")


def _strings(node: ast.AST) -> Iterator[str]:
    for n in ast.walk(node):
        if isinstance(n, ast.Constant) and isinstance(n.value, str):
            yield n.value


def flag_texts_in_raises(source: str) -> list[int]:
    """Line numbers of `raise` statements whose message text holds a command-line flag (`--name`)."""
    return sorted({node.lineno for node in ast.walk(ast.parse(source))
                   if isinstance(node, ast.Raise) and node.exc is not None
                   and any(_FLAG.search(s) for s in _strings(node.exc))})


def named_parameters(source: str) -> set[str]:
    """The literal names passed to `param(...)` (twin.errors) in a source."""
    return {n.args[0].value for n in ast.walk(ast.parse(source))
            if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id == "param" and n.args
            and isinstance(n.args[0], ast.Constant) and isinstance(n.args[0].value, str)}


def test_flag_text_finder() -> None:
    src = ('raise E(f"--fps must be > 0, got {x}")\nraise E("a - b -- c")\nraise E(f"{param(\'fps\')} bad")\n'
           'x = "--fps"\nraise E("the run " f"needs --model forward")\n')
    assert flag_texts_in_raises(src) == [1, 5]
    assert named_parameters(src) == {"fps"}


_LIBRARY_FILES = sorted(p for m, p in MODULES.items() if not (m == "twin.cli" or m.startswith("twin.cli.")))


@pytest.mark.parametrize("path", [p.relative_to(ROOT).as_posix() for p in _LIBRARY_FILES])
def test_no_cli_flag_in_a_library_raise(path: str) -> None:
    """The library names parameters (`twin.errors.param`); the CLI writes them as flags (`twin.cli.flags`)."""
    lines = flag_texts_in_raises((ROOT / path).read_text(encoding="utf-8"))
    assert not lines, f"{path}: a raise names a command-line flag on line(s) {lines}; use twin.errors.param"


def test_every_named_parameter_has_a_flag() -> None:
    from twin.cli.flags import FLAGS

    named = set().union(*(named_parameters(p.read_text(encoding="utf-8")) for p in _LIBRARY_FILES))
    assert {"fps", "overrides", "final_ratios"} <= named  # the finder sees the library's parameters
    missing = sorted(named - set(FLAGS))
    assert not missing, f"parameters named in library errors without a flag in twin.cli.flags.FLAGS: {missing}"


def old_paths_used(source: str, moved: set[str]) -> list[int]:
    """Lines where code (not text) names a moved module by its old path: `import twin.X`, `from twin.X import`,
    `from twin import X`, `twin.X.attr`."""
    lines = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            if any(a.name.split(".")[:2] in (["twin", m] for m in moved) for a in node.names):
                lines.add(node.lineno)
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            parts = node.module.split(".")
            if (parts[0] == "twin" and len(parts) > 1 and parts[1] in moved) or (
                    node.module == "twin" and any(a.name in moved for a in node.names)):
                lines.add(node.lineno)
        elif (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "twin"
              and node.attr in moved):
            lines.add(node.lineno)
    return sorted(lines)


def test_old_path_finder() -> None:
    src = ("import twin.wltc\nfrom twin.measured import x\nfrom twin import api, measured\ny = twin.wltc.f()\n"
           "from twin.lab import measured\nimport twin.lab.wltc\n'twin.wltc in a string'\n")
    assert old_paths_used(src, {"wltc", "measured"}) == [1, 2, 3, 4]


def test_the_code_imports_moved_modules_by_their_new_path() -> None:
    """`twin.wltc`, `from twin import measured`, ... still work for scripts (lazy aliases in twin/__init__), but
    the package, its tests and benchmarks name the new homes (twin.lab.*, twin.backward.battery_solver)."""
    import twin

    assert getattr(twin, "measured") is importlib.import_module("twin.lab.measured")  # noqa: B009 - the alias works
    moved = set(twin._MOVED)  # noqa: SLF001
    bad = []
    for folder in ("twin", "controllers", "tests", "benchmarks"):
        for f in sorted((ROOT / folder).rglob("*.py")):
            bad += [f"{f.relative_to(ROOT)}:{k}" for k in old_paths_used(f.read_text(encoding="utf-8"), moved)]
    assert not bad, "old module paths (use twin.lab.* / twin.backward.battery_solver): " + ", ".join(bad)
