"""The package layout: stages import one way, no import cycle, the host scene has no JAX, modules stay small,
every public name has a docstring, and a public function's ``Args:`` entries are exactly its parameters.

The import graph is read from the source (every `import` and `from ... import`, at module level or inside a
function), so the check needs no import side effects and sees imports that only run on some paths.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import re
import subprocess
import sys
from pathlib import Path

import pytest

import jaxss

PKG = Path(jaxss.__file__).resolve().parent
# The pipeline, upstream first: a module may import its own stage and the stages before it, never after.
STAGES = ("io", "scene", "trace", "render", "sampling", "metrics", "study", "cli")
# What a stage must not know, beyond the order: metrics know nothing of rays, scenes or sampling.
MAY_NOT_IMPORT = {"metrics": {"scene", "trace", "render", "sampling"}, "io": set(STAGES) - {"io"}}
PUBLIC = ("scene", "trace", "render", "sampling", "sampling.sas", "metrics", "study", "cli", "io")
MAX_LINES = 400


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PKG.rglob("*.py")):
        parts = path.relative_to(PKG.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


MODULES = _modules()


def _imports(name: str, path: Path) -> set[str]:
    """The jaxss modules that module `name` imports (a `from P import x` names P.x when that is a module)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] == "jaxss"}
        elif isinstance(node, ast.ImportFrom):
            assert not node.level, f"{name}: relative import (the house imports by absolute name)"
            mod = node.module or ""
            if mod.split(".")[0] != "jaxss":
                continue
            subs = {f"{mod}.{a.name}" for a in node.names if f"{mod}.{a.name}" in MODULES}
            out |= subs or {mod}
            if len(subs) < len(node.names):
                out.add(mod)
    return {m for m in out if m in MODULES and m != name}


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _stage(name: str) -> str | None:
    parts = name.split(".")
    return parts[1] if len(parts) > 1 else None  # `jaxss` itself (the top-level re-exports) has no stage


def test_every_module_belongs_to_a_stage():
    stray = [m for m in MODULES if m != "jaxss" and _stage(m) not in STAGES]
    assert not stray, f"modules outside the stage packages: {stray}"


def backward_imports(graph: dict[str, set[str]]) -> list[str]:
    """The imports that run against the stage order (or that a stage may not make)."""
    wrong = []
    for name, deps in graph.items():
        s = _stage(name)
        if s is None:
            continue
        for d in deps:
            t = _stage(d)
            if t is None:
                wrong.append(f"{name} imports the top-level package")
            elif STAGES.index(t) > STAGES.index(s) or t in MAY_NOT_IMPORT.get(s, ()):
                wrong.append(f"{name} ({s}) imports {d} ({t})")
    return wrong


def find_cycles(graph: dict[str, set[str]]) -> list[str]:
    """Import cycles, each as ``a -> b -> a`` (depth-first search)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    cycles = []

    def visit(m, path):
        state[m] = 1
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                cycles.append(" -> ".join(path[path.index(d) :] + [d]))
            elif d not in state:
                visit(d, path + [d])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    return cycles


def test_imports_run_one_way_through_the_stages():
    wrong = backward_imports(GRAPH)
    assert not wrong, "\n".join(wrong)


def test_there_is_no_import_cycle():
    cycles = find_cycles(GRAPH)
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


def test_the_graph_checks_catch_a_cycle_and_a_backward_import():
    fake = {
        "jaxss.trace._a": {"jaxss.render._b"},
        "jaxss.render._b": {"jaxss.trace._a"},
        "jaxss.metrics": {"jaxss.trace._a"},
    }
    assert backward_imports(fake) == [
        "jaxss.trace._a (trace) imports jaxss.render._b (render)",
        "jaxss.metrics (metrics) imports jaxss.trace._a (trace)",
    ]
    assert find_cycles(fake) == ["jaxss.trace._a -> jaxss.render._b -> jaxss.trace._a"]
    # and the real graph is read: a package's __init__ imports its private modules
    assert GRAPH["jaxss.trace"] >= {"jaxss.trace._geometry", "jaxss.trace._tiles", "jaxss.trace._status"}
    assert "jaxss.trace" in GRAPH["jaxss.render._samples"]


def test_the_host_scene_imports_no_jax():
    for name, path in MODULES.items():
        if _stage(name) != "scene":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            mods = [a.name for a in node.names] if isinstance(node, ast.Import) else []
            if isinstance(node, ast.ImportFrom) and node.module:
                mods = [node.module]
            assert not any(m.split(".")[0] in ("jax", "jaxlib", "jaxtyping") for m in mods), f"{name} imports {mods}"


def test_private_modules_are_private_and_small():
    for name, path in MODULES.items():
        n = len(path.read_text().splitlines())
        assert n <= MAX_LINES, f"{path.relative_to(PKG.parent)} has {n} lines (at most {MAX_LINES})"
        leaf = name.split(".")[-1]
        if path.name != "__init__.py" and name not in ("jaxss.metrics", "jaxss.cli.__main__"):
            assert leaf.startswith("_"), f"{name}: implementation modules are private (`_name.py`)"


def _public_objects(package: str):
    mod = importlib.import_module(f"jaxss.{package}")
    for n in mod.__all__:
        obj = getattr(mod, n)  # every listed name exists
        if inspect.ismodule(obj):  # a namespace such as jaxss.io.atomic: its public functions
            for m, f in vars(obj).items():
                if inspect.isfunction(f) and not m.startswith("_") and f.__module__ == obj.__name__:
                    yield f"{n}.{m}", f
        else:
            yield n, obj


# An entry of a Google-style ``Args:`` section: ``name: ...``, ``name (type): ...``, ``a, b: ...``, ``**name: ...``
_ARGS_ENTRY = re.compile(r"(\*{0,2}\w+(?:\s*,\s*\*{0,2}\w+)*)\s*(?:\([^)]*\))?\s*:(?:\s|$)")


def args_entries(doc: str) -> tuple[list[str], list[str]] | None:
    """The names a docstring's ``Args:`` section lists as entries (stars dropped), and its lines at the entries'
    indentation that are no entry; None when the docstring has no ``Args:`` line."""
    lines = doc.splitlines()
    head = next((i for i, line in enumerate(lines) if line.strip() == "Args:"), None)
    if head is None:
        return None
    base = len(lines[head]) - len(lines[head].lstrip())
    names, stray, indent = [], [], None
    for line in lines[head + 1 :]:
        if not line.strip():
            continue
        depth = len(line) - len(line.lstrip())
        if depth <= base:  # the next section (Returns:, Raises:, ...)
            break
        indent = depth if indent is None else indent
        if depth > indent:  # an entry's continuation
            continue
        m = _ARGS_ENTRY.match(line.strip())
        if m:
            names += [n.strip().lstrip("*") for n in m[1].split(",")]
        else:
            stray.append(line.strip())
    return names, stray


def _doc_problem(obj) -> str | None:
    """Why `obj`'s docstring falls short: missing; with several lines, no ``Args:`` section or one whose entries
    are not exactly the parameters; on one line, a parameter it does not name as a word."""
    if not (inspect.isfunction(obj) or inspect.isclass(obj) or hasattr(obj, "lower")):
        return None  # constants and tables
    doc = inspect.getdoc(obj) or ""
    if not doc.strip() or (inspect.isclass(obj) and doc == inspect.getdoc(type(obj))):
        return "no docstring"
    if inspect.isclass(obj):
        return None
    try:
        params = [p for p in inspect.signature(obj).parameters if p not in ("self", "cls")]
    except (TypeError, ValueError):
        return None
    if not params:
        return None
    entries = args_entries(doc)
    if entries is None:
        if "\n" in doc.strip():
            return "no Args: section"
        unnamed = [p for p in params if not re.search(rf"\b{re.escape(p)}\b", doc)]
        return f"one line that does not name {unnamed}" if unnamed else None
    names, stray = entries
    problems = []
    if missing := [p for p in params if p not in names]:
        problems.append(f"no Args: entry for {missing}")
    if unknown := [n for n in names if n not in params]:
        problems.append(f"Args: entries for no parameter {unknown}")
    if stray:
        problems.append(f"Args: lines that are no `name:` entry {stray}")
    return "; ".join(problems) or None


@pytest.mark.parametrize("package", PUBLIC)
def test_public_names_are_listed_and_documented(package):
    mod = importlib.import_module(f"jaxss.{package}")
    assert mod.__doc__ and mod.__doc__.strip(), f"jaxss.{package} has no module docstring"
    assert getattr(mod, "__all__", None), f"jaxss.{package} has no __all__"
    missing = [f"{n} ({p})" for n, obj in _public_objects(package) if (p := _doc_problem(obj))]
    assert not missing, f"jaxss.{package}: undocumented {missing}"


def test_the_docstring_check_can_fail():
    def bare(x, y):
        pass

    def one_line(x, y):
        """Adds x."""

    def inside_a_word(n):
        """The mean."""

    def two_lines(x):
        """Does a thing.

        At length."""

    def good(x, y):
        """The sum of `x` and `y`."""

    def named_in_prose_only(x, y):
        """The sum.

        Args:
            x: a number, added to y.

        Returns:
            The sum.
        """

    def stale_entry(x):
        """The double.

        Args:
            x: a number.
            y: gone.
        """

    def not_an_entry(x):
        """The double.

        Args:
            the number x, doubled.
        """

    def entry_in_returns(x, y):
        """The sum.

        Args:
            x: a number.

        Returns:
            y: the sum.
        """

    def good_args(x, y, z, *rest, **options):
        """The sum.

        Args:
            x (float): a number, and
                more about it: on a second line.
            y, z: numbers.
            *rest: more numbers.
            **options: settings.

        Returns:
            The sum.
        """

    assert _doc_problem(bare) == "no docstring"
    assert _doc_problem(one_line) == "one line that does not name ['y']"
    assert _doc_problem(inside_a_word) == "one line that does not name ['n']"
    assert _doc_problem(two_lines) == "no Args: section"
    assert _doc_problem(good) is None
    assert _doc_problem(named_in_prose_only) == "no Args: entry for ['y']"
    assert _doc_problem(stale_entry) == "Args: entries for no parameter ['y']"
    assert _doc_problem(not_an_entry) == (
        "no Args: entry for ['x']; Args: lines that are no `name:` entry ['the number x, doubled.']"
    )
    assert _doc_problem(entry_in_returns) == "no Args: entry for ['y']"
    assert args_entries(inspect.getdoc(good_args)) == (["x", "y", "z", "rest", "options"], [])
    assert _doc_problem(good_args) is None


def test_every_module_imports_in_a_fresh_interpreter():
    # (the first import runs jaxss/__init__, which imports every stage; the stage order is checked above)
    order = sorted(
        (m for m in MODULES if m != "jaxss.cli.__main__"), key=lambda m: (STAGES.index(_stage(m) or "io"), m)
    )
    code = f"import importlib\nfor m in {order!r}:\n    importlib.import_module(m)\nprint('ok')"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]


def test_the_top_level_keeps_its_names():
    for n in jaxss.__all__:
        assert getattr(jaxss, n) is not None
    # every name `import jaxss` offered before the stages had packages (notebooks and configs use them)
    before = """METHODS VARIANTS Camera Effects Hit Light Material Object SampleCache Scene SceneError Texture
    TraceConfig any_hit budget_threshold budget_threshold_time build_camera_tiles build_geometry camera_closest_hit
    closest_hit closest_hit_bruteforce compile_scene derive_effects get_scene list_builtins load_scene prepare psnr
    reference render_grid render_method render_samples render_sas score ssim""".split()
    assert set(before) <= set(jaxss.__all__)


def _layout_table() -> dict[str, tuple[str, str]]:
    """The README's layout table: {package path: (what it owns, what it knows nothing of)}."""
    readme = (PKG.parent / "README.md").read_text()
    rows = {}
    for line in readme.splitlines():
        if line.startswith("| `jaxss/"):
            cells = [c.strip() for c in line.strip().strip("|").split(" | ")]
            rows[cells[0].strip("`")] = (cells[1], cells[2] if len(cells) > 2 else "")
    return rows


def test_the_readme_layout_table_names_every_module():
    import re

    table = _layout_table()
    missing = []
    for path in MODULES.values():
        rel = path.relative_to(PKG.parent)
        if rel.name in ("__init__.py", "__main__.py") or not rel.name.startswith("_"):
            continue
        row = table.get(str(rel.parent) + "/")
        if row is None or not re.search(rf"`{re.escape(rel.stem)}`", row[0]):
            missing.append(str(rel))
    assert not missing, f"README layout table does not name {missing}"


def _names_imported_from(package: str, source: str) -> set[str]:
    """The names the modules of stage `package` import from the public package `source` (jaxss.trace ...)."""
    out = set()
    for name, path in MODULES.items():
        if _stage(name) != package:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module == source:
                out |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith(source + "."):
                out.add(node.module)  # a private module of the package: never allowed below
    return out


def test_the_readme_layout_table_says_what_each_stage_knows_nothing_of():
    import re

    table = _layout_table()
    for pkg in ("io", "scene", "trace", "render", "sampling", "metrics"):
        key = "jaxss/metrics.py" if pkg == "metrics" else f"jaxss/{pkg}/"
        assert key in table, key
    # io knows no other stage, the host scene no JAX (both checked above); the stages after their own know
    # only what the table names
    assert "no other stage" in table["jaxss/io/"][1] and "no `jax` import" in table["jaxss/scene/"][1]
    for pkg in ("trace", "render", "sampling"):
        assert "no later stage" in table[f"jaxss/{pkg}/"][1]
    assert "no stage but `io`" in table["jaxss/metrics.py"][1]
    assert {_stage(d) for n, deps in GRAPH.items() if _stage(n) == "metrics" for d in deps} <= {"metrics", "io"}
    study = table["jaxss/study/"][1]
    for source in ("jaxss.trace", "jaxss.render"):
        listed = set(re.findall(r"`(\w+)`", study.split(f"of `{source}` only ")[1].split(", of ")[0]))
        used = _names_imported_from("study", source)
        assert used <= listed, f"study imports {sorted(used - listed)} from {source}, which the README denies"
