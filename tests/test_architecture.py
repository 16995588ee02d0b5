"""The house stays readable: no import circles, imports only go down the layers, small parts.

The import graph is read from the source (every ``import``, at module level or
inside a function), so a lazy import cannot hide a circle. The layer order is
the one the README's Layout section describes.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("pipeline", "model")

#: lowest layer first; a module may import its own layer or lower ones only
LAYERS: tuple[tuple[str, ...], ...] = (
    ("model",),
    ("pipeline", "pipeline.errors", "pipeline.versions", "pipeline.tables", "pipeline.types"),
    ("pipeline.outdir",),
    ("pipeline.config_errors",),
    ("pipeline.config",),
    ("pipeline.params", "pipeline.dsp"),
    ("pipeline.io",),
    ("pipeline.wide",),
    ("pipeline.analysis", "pipeline.comfort"),
    ("pipeline.live",),
    ("pipeline.context",),
    ("pipeline.fit",),
    ("pipeline.results",),
    ("pipeline.tune",),
    ("pipeline.campaign", "pipeline.hotspots", "pipeline.stability_table"),
    ("pipeline.outputs",),
    ("pipeline.commands",),
)
#: modules allowed over MAX_MODULE_LINES, each one cohesive thing (listed in the README)
LARGE_MODULES: dict[str, str] = {}  # none needs it today
MAX_MODULE_LINES = 500
#: longest function body (docstring excluded), lines
MAX_FUNCTION_LINES = 60


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for f in (ROOT / pkg).rglob("*.py"):
            parts = f.relative_to(ROOT).with_suffix("").parts
            out[".".join(p for p in parts if p != "__init__")] = f
    return out


MODULES = _modules()


def _imports(name: str, path: Path) -> list[tuple[str, str | None, int]]:
    """``(module imported, name imported from it or None, line)`` of every import in ``path``."""
    pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out += [(a.name, None, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            for a in node.names:
                sub = f"{base}.{a.name}"
                out.append(
                    (sub, None, node.lineno) if sub in MODULES else (base, a.name, node.lineno)
                )
    return out


def _edges() -> dict[str, set[str]]:
    edges: dict[str, set[str]] = {m: set() for m in MODULES}
    for m, f in MODULES.items():
        for target, _, _ in _imports(m, f):
            if target in MODULES and target != m:
                edges[m].add(target)
    return edges


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(edges[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def _layer(module: str) -> int:
    best, rank = -1, None
    for i, names in enumerate(LAYERS):
        for n in names:
            if (module == n or module.startswith(n + ".")) and len(n) > best:
                best, rank = len(n), i
    if rank is None:
        raise AssertionError(f"{module} is in no layer of tests/test_architecture.py")
    return rank


def test_the_graph_is_read_from_the_real_tree():
    assert "pipeline.commands.cli" in MODULES and "model.spectral" in MODULES
    assert "pipeline.analysis.stage" in _edges()["pipeline.commands.process_run"]


def test_no_import_circles():
    assert _cycles(_edges()) == []


def test_a_circle_would_be_found():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == [["a", "b", "c"]]


def test_model_never_imports_pipeline():
    bad = [
        f"{m} line {line}: imports {t}"
        for m, f in MODULES.items()
        if m.startswith("model")
        for t, _, line in _imports(m, f)
        if t == "pipeline" or t.startswith("pipeline.")
    ]
    assert bad == []


def test_every_module_is_in_a_layer():
    for m in MODULES:
        _layer(m)


def test_imports_only_go_down_the_layers():
    edges = _edges()
    up = [
        f"{m} (layer {_layer(m)}) imports {t} (layer {_layer(t)})"
        for m in sorted(edges)
        for t in sorted(edges[m])
        if _layer(t) > _layer(m)
    ]
    assert up == []


def test_no_module_uses_another_modules_private_names():
    bad = [
        f"{m} line {line}: {name} from {t}"
        for m, f in MODULES.items()
        for t, name, line in _imports(m, f)
        if name and name.startswith("_") and t in MODULES and t != m
    ]
    assert bad == []


@pytest.mark.parametrize("module", sorted(MODULES))
def test_modules_stay_under_500_lines(module):
    n = len(MODULES[module].read_text(encoding="utf-8").splitlines())
    if module in LARGE_MODULES:
        return
    assert n <= MAX_MODULE_LINES, f"{module} has {n} lines"


def _body_lines(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    first = fn.body[0]
    doc = isinstance(first, ast.Expr) and isinstance(getattr(first, "value", None), ast.Constant)
    start = first.end_lineno + 1 if doc and len(fn.body) > 1 else fn.body[0].lineno
    return fn.end_lineno - start + 1


def test_functions_stay_under_60_lines():
    long = [
        f"{m}.{fn.name}: {_body_lines(fn)} lines"
        for m, f in MODULES.items()
        for fn in ast.walk(ast.parse(f.read_text(encoding="utf-8")))
        if isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef)
        and _body_lines(fn) > MAX_FUNCTION_LINES
    ]
    assert long == []


def _layout_section() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    start = text.index("## Layout")
    end = text.find("\n## ", start + 1)
    return text[start : end if end > 0 else None]


def test_the_readme_layout_names_every_module_and_folder():
    layout = _layout_section()
    missing = [
        m
        for m, f in MODULES.items()
        if f.name != "__init__.py" and f"`{f.stem}`" not in layout and f"{f.stem}," not in layout
    ]
    folders = {p.parent.relative_to(ROOT).as_posix() for p in MODULES.values()}
    missing += [d for d in sorted(folders) if f"{d.split('/')[-1]}/" not in layout]
    tops = [p.name for p in ROOT.iterdir() if p.is_dir() and not p.name.startswith(".")]
    missing += [
        t
        for t in ("bench", "data", "docs", "reports", "tests")
        if t in tops and f"`{t}/" not in layout
    ]
    assert missing == []
