"""The package's layout holds: layers import only those below them, no import circle, no
process-wide mutable state outside the Renderer, small units, and ``import vrwarp`` changes
nothing in the host program (docs/architecture.md)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "vrwarp"

# Each module's layer; a module may import only modules of a lower layer, or of its own package
# (same layer) as long as that makes no circle. Prefixes match a module and its submodules.
LAYERS = [
    (0, ("vrwarp.errors", "vrwarp._version", "vrwarp._validate")),
    (1, ("vrwarp.scene", "vrwarp.settings", "vrwarp.metrics")),  # metrics: the PSNR the estimate and studies share
    (1, ("vrwarp.kernels",)),  # imports only warp and itself (checked below)
    (2, ("vrwarp.effects", "vrwarp.io", "vrwarp.defaults")),
    (3, ("vrwarp.picture",)),
    (2, ("vrwarp.datasets",)),  # the gallery data registry and its checked download
    (3, ("vrwarp.device", "vrwarp.usd", "vrwarp.readers")),  # vrwarp.readers: the public face of io.readers
    (4, ("vrwarp.driver",)),
    (5, ("vrwarp.renderer", "vrwarp.estimate")),  # estimate: pure functions the Renderer calls
    (6, ("vrwarp.jobs",)),
    (7, ("vrwarp.animation", "vrwarp.farm", "vrwarp.farm_worker", "vrwarp.studies")),
    (8, ("vrwarp.cli", "vrwarp.__main__")),
    (9, ("vrwarp",)),  # the public API: nothing inside the package imports it
]
MAX_FUNCTION_LINES = 120  # a function's own lines (nested functions count as their own units)
MAX_CLASS_LINES = 400


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _layer(module: str) -> int:
    best, rank = -1, None
    for r, prefixes in LAYERS:
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > best:
                best, rank = len(p), r
    assert rank is not None, f"{module} has no layer in tests/test_layout.py"
    return rank


def _imports(module: str, path: Path) -> set[str]:
    """vrwarp modules imported anywhere in the module (top level or inside functions)."""
    tree = ast.parse(path.read_text())
    is_pkg = path.name == "__init__.py"
    base = module.split(".") if is_pkg else module.split(".")[:-1]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split(".")[0] == "vrwarp")
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                target = base[: len(base) - node.level + 1] + (node.module.split(".") if node.module else [])
                target = ".".join(target)
            else:
                target = node.module or ""
            if target.split(".")[0] != "vrwarp":
                continue
            for a in node.names:
                sub = f"{target}.{a.name}"
                found.add(sub if sub in MODULES else target)
    found.discard(module)
    return found


GRAPH = {m: _imports(m, p) for m, p in MODULES.items()}


@pytest.mark.parametrize("module", sorted(MODULES))
def test_layers(module):
    """Each module imports only modules of lower layers (or its own package's siblings)."""
    rank = _layer(module)
    for dep in sorted(GRAPH[module]):
        same_package = dep.rsplit(".", 1)[0] == module.rsplit(".", 1)[0] or dep.startswith(module + ".")
        assert _layer(dep) < rank or (_layer(dep) == rank and same_package) or (
            _layer(dep) == rank and dep.split(".")[:2] == module.split(".")[:2]), \
            f"{module} (layer {rank}) imports {dep} (layer {_layer(dep)})"


def test_no_import_circle():
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for d in GRAPH.get(m, ()):
            if d not in GRAPH:
                continue
            if state.get(d) == 1:
                raise AssertionError("import circle: " + " -> ".join(stack[stack.index(d):] + [d]))
            if d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(GRAPH):
        if m not in state:
            visit(m)


def test_kernels_import_only_warp_and_themselves():
    for module, path in MODULES.items():
        if not module.startswith("vrwarp.kernels"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and not node.level:
                names = [node.module or ""]
            for name in names:
                top = name.split(".")[0]
                assert top in sys.stdlib_module_names or top == "warp" or name.startswith("vrwarp.kernels"), \
                    f"{module} imports {name}"
            if isinstance(node, ast.ImportFrom) and node.level > 1:
                raise AssertionError(f"{module} imports from outside kernels/ ({'.' * node.level}{node.module})")
    assert "vrwarp" not in GRAPH["vrwarp.cli"] and not any(
        d.startswith("vrwarp.cli") for m, deps in GRAPH.items() if not m.startswith(("vrwarp.cli", "vrwarp.__main__"))
        for d in deps), "nothing imports the CLI"


# module-level containers that are state, not constants (constants are UPPER_CASE)
_MUTABLE_CALLS = {"dict", "list", "set", "WeakKeyDictionary", "WeakValueDictionary", "OrderedDict", "defaultdict",
                  "Lock", "RLock", "ThreadPoolExecutor"}
_ALLOWED_STATE = {("vrwarp.renderer", "_default"), ("vrwarp.renderer", "_default_lock")}  # the default Renderer


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_module_level_mutable_state(module):
    """Caches, pools, switches and executors belong to a Renderer (or a Dask worker's state), not a module."""
    tree = ast.parse(MODULES[module].read_text())
    for node in ast.walk(tree):
        assert not isinstance(node, ast.Global), f"{module}:{node.lineno}: 'global' rebinds module state"
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(
            node, ast.AnnAssign) and node.value is not None else []
        value = getattr(node, "value", None)
        for t in targets:
            if not isinstance(t, ast.Name) or t.id.isupper() or t.id.startswith("__"):
                continue
            mutable = isinstance(value, (ast.Dict, ast.List, ast.Set, ast.DictComp, ast.ListComp, ast.SetComp))
            if isinstance(value, ast.Call):
                f = value.func
                mutable = (f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")) in _MUTABLE_CALLS
            assert not mutable or (module, t.id) in _ALLOWED_STATE, \
                f"{module}:{node.lineno}: module-level mutable {t.id!r}"


def _own_lines(node) -> int:
    total = node.end_lineno - node.lineno + 1
    if isinstance(node, ast.ClassDef):
        return total
    nested = [c for c in ast.walk(node) if c is not node and isinstance(c, (ast.FunctionDef, ast.AsyncFunctionDef))]
    outer = [c for c in nested if not any(c is not o and o.lineno <= c.lineno and c.end_lineno <= o.end_lineno
                                          for o in nested)]
    return total - sum(c.end_lineno - c.lineno + 1 for c in outer)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_units_are_small(module):
    for node in ast.walk(ast.parse(MODULES[module].read_text())):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            assert _own_lines(node) <= MAX_FUNCTION_LINES, f"{module}.{node.name}: {_own_lines(node)} lines"
        elif isinstance(node, ast.ClassDef):
            assert _own_lines(node) <= MAX_CLASS_LINES, f"{module}.{node.name}: {_own_lines(node)} lines"


def test_import_changes_nothing_in_the_host():
    """``import vrwarp`` (and its public modules) leaves warning filters alone and loads no heavy library."""
    code = ("import sys, warnings, numpy; before = list(warnings.filters); "
            "import vrwarp, vrwarp.renderer, vrwarp.animation, vrwarp.readers, vrwarp.studies.scenes; "
            "assert warnings.filters == before, 'warning filters changed'; "
            "heavy = [m for m in ('warp', 'pxr', 'OpenImageIO', 'distributed', 'tqdm') if m in sys.modules]; "
            "assert not heavy, heavy; print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def test_docs_stay_inside_the_repository():
    """README, docs, scenes, examples and the package cite the rendering model in docs/, never ../shared."""
    root = PACKAGE.parent
    for path in [root / "README.md", *root.glob("docs/**/*.md"), *root.glob("scenes/**/*.usda"),
                 *root.glob("examples/*.py"), *PACKAGE.rglob("*.py")]:
        assert "../shared" not in path.read_text(errors="replace"), path
