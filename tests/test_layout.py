"""The layout's boundaries: what each package may import, no import circles, no folder back-and-forth.

The import graph is read from the source (every `import` and `from ... import`, at module level or inside
a function), so a lazy import cannot hide a dependency.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 500


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules(package: str) -> dict[str, Path]:
    return {_module_name(p): p for p in sorted((ROOT / package).rglob("*.py"))}


def _imports(path: Path, name: str) -> set[str]:
    """Every module `path` imports (absolute names; relative imports resolved)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                module = ".".join([*base, node.module] if node.module else base)
            else:
                module = node.module or ""
            out.add(module)
            # `from package import module` imports the module.
            out.update(f"{module}.{alias.name}" for alias in node.names)
    return out


def _graph(package: str) -> dict[str, set[str]]:
    modules = _modules(package)
    return {
        name: {m for m in _imports(path, name) if m in modules and m != name}
        for name, path in modules.items()
    }


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of `graph` (a list of nodes, first repeated at the end), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return [*stack[stack.index(nxt) :], nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def _part(module: str, depth: int = 2) -> str:
    """The layer a module belongs to: its sub-package (sim_backend.world), or itself at the top."""
    return ".".join(module.split(".")[:depth])


@pytest.mark.parametrize("package", ["sim_backend", "training"])
def test_no_module_imports_itself_back_through_others(package: str) -> None:
    graph = _graph(package)
    assert _cycle(graph) is None, f"import circle: {' -> '.join(_cycle(graph))}"


@pytest.mark.parametrize("package", ["sim_backend", "training"])
def test_sub_packages_import_each_other_one_way_only(package: str) -> None:
    folders: dict[str, set[str]] = {}
    for module, deps in _graph(package).items():
        here = _part(module)
        folders.setdefault(here, set()).update(_part(d) for d in deps if _part(d) != here)
    assert _cycle(folders) is None, f"sub-packages back and forth: {' -> '.join(_cycle(folders))}"


def test_the_import_graph_reader_finds_circles_and_lazy_imports(tmp_path: Path) -> None:
    # The checks above are only as good as the reader: a constructed package with a circle through a
    # lazy (function-level) import and a relative import must be seen as one.
    src = "def f():\n    from pkg.b import x\n"
    graph = {"pkg.a": {"pkg.b"}, "pkg.b": {"pkg.a"}, "pkg.c": {"pkg.a"}}
    assert _cycle(graph) in (["pkg.a", "pkg.b", "pkg.a"], ["pkg.b", "pkg.a", "pkg.b"])
    assert _cycle({"pkg.a": {"pkg.b"}, "pkg.b": set()}) is None
    path = tmp_path / "a.py"
    path.write_text(src + "from . import c\n")
    assert {"pkg.b", "pkg.c"} <= _imports(path, "pkg.a")


def test_sim_backend_files_stay_small() -> None:
    long = {
        name: n
        for name, path in _modules("sim_backend").items()
        if (n := len(path.read_text().splitlines())) > MAX_LINES
    }
    assert not long, f"files over {MAX_LINES} lines (one idea per file): {long}"


def test_the_add_on_never_imports_training_or_torch() -> None:
    offenders = {}
    for path in sorted((ROOT / "addon").glob("*.py")):
        bad = {m for m in _imports(path, f"addon.{path.stem}") if m.split(".")[0] in ("training", "torch")}
        if bad:
            offenders[path.name] = sorted(bad)
    assert not offenders, offenders


_BLOCKER = """
import importlib, sys
blocked = set(sys.argv[1].split(","))
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in blocked:
            raise ImportError(f"{name} is blocked here")
sys.meta_path.insert(0, Block())
for name in sys.argv[2:]:
    importlib.import_module(name)
print("imported", len(sys.argv) - 2)
"""


def _import_blocked(blocked: str, modules: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", _BLOCKER, blocked, *modules], cwd=ROOT, capture_output=True, text=True
    )


def test_every_sim_backend_module_imports_without_torch() -> None:
    modules = [m for m in _modules("sim_backend") if not m.endswith("__main__")]
    done = _import_blocked("torch", modules)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == f"imported {len(modules)}"


# What Blender's UI process imports from sim_backend (the add-on's menus, shot checks, clip export,
# reading recordings): none of it may need MuJoCo (it fails inside Blender on some Windows builds).
UI_MODULES = [
    "sim_backend.skill.catalog",
    "sim_backend.skill.clip_format",
    "sim_backend.strategy.registry",
    "sim_backend.settings",
    "sim_backend.io.recording",
    "sim_backend.world.dimensions",
]


def test_what_the_add_ons_ui_imports_needs_no_mujoco() -> None:
    done = _import_blocked("mujoco,torch", UI_MODULES)
    assert done.returncode == 0, done.stderr[-2000:]
    # ... and the blocker works: the ball world does need MuJoCo.
    assert _import_blocked("mujoco", ["sim_backend.world.ball_world"]).returncode != 0
