"""The README's layout claims, each checked on the source (ast; nothing of it is imported):

* ``maglev/`` has no web imports: no module of the ``web`` extra, nothing of ``app`` (the service builds on
  the core, never the other way; its subcommands come in by the ``maglev_lab.commands`` entry points);
* no import circle inside ``maglev``: an import inside a function counts as much as one at the top (it
  only hides a circle until the function runs);
* data flows one way: parameters -> plant -> engine <- controller; the reports and checks that run the
  engine (the design report, the paper check) sit above it, the worksheets above them;
* ``app/live/viser_compat.py`` alone touches viser's internals: its private modules and attributes.
"""

from __future__ import annotations

import ast
import importlib.util
import sys
from pathlib import Path

import pytest

from app.cli import WEB_PACKAGES

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text(encoding="utf-8")

#: the web extra's top-level modules: one list, the one the service's CLI names in its "install maglev-lab[web]"
WEB = set(WEB_PACKAGES)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules(package: str) -> dict[str, Path]:
    return {_module_name(f): f for f in sorted((ROOT / package).rglob("*.py"))}


def _imports(name: str, path: Path, known: set[str]) -> list[tuple[int, str]]:
    """Every module ``path`` imports, at its top or inside a function: ``from a.b import c`` is ``a.b.c``
    where that is a module of ``known``, else ``a.b``; relative imports resolved."""
    is_pkg = path.name == "__init__.py"
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                pkg = name.split(".") if is_pkg else name.split(".")[:-1]
                pkg = pkg[:len(pkg) - node.level + 1]
                base = ".".join(pkg + ([node.module] if node.module else []))
            for a in node.names:
                full = f"{base}.{a.name}"
                out.append((node.lineno, full if full in known else base))
    return out


def _graph(package: str = "maglev") -> dict[str, set[str]]:
    """Module -> the modules of ``package`` it names. A package's ``__init__`` that Python runs on the way to
    a submodule is not an edge of its own: ``maglev/__init__`` imports the engine, and every module below
    would otherwise be in one circle with it."""
    mods = _modules(package)
    known = set(mods)
    graph: dict[str, set[str]] = {}
    for name, path in mods.items():
        targets = set()
        for _, target in _imports(name, path, known):
            while target and target not in known:  # a name inside a module: the module
                target = target.rpartition(".")[0]
            if target and target != name:
                targets.add(target)
        graph[name] = targets
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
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

    old = sys.getrecursionlimit()
    sys.setrecursionlimit(max(old, 10_000))
    try:
        for v in sorted(graph):
            if v not in index:
                visit(v)
    finally:
        sys.setrecursionlimit(old)
    return out


def test_the_readme_says_what_this_file_checks():
    assert "| `maglev/` | physics, control, design, simulation engine, analysis (no web imports) |" in README
    assert "`live/viser_compat.py` alone touches viser's internals" in README
    assert "Data flows one way: parameters -> plant -> engine <- controller; engine -> session -> web." in README


def test_the_core_imports_nothing_of_the_service_nor_of_the_web_extra():
    mods = _modules("maglev")
    found = [f"{path.relative_to(ROOT)}:{line}: {target}"
             for name, path in mods.items() for line, target in _imports(name, path, set(mods))
             if target.split(".")[0] in WEB | {"app"}]
    assert not found, "\n".join(found)


def test_the_web_list_is_the_web_extra():
    import tomllib

    extra = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]["optional-dependencies"]
    dists = {d.split(">")[0].split("=")[0].split("<")[0].split("[")[0].strip().lower() for d in extra["web"]}
    # distribution -> the module it installs, where the names differ
    as_module = {"markdown-it-py": "markdown_it", "pydantic-settings": "pydantic_settings",
                 "fastapi-offline": "fastapi_offline", "pylti1p3next": "pylti1p3", "prometheus-client": "prometheus_client"}
    assert {as_module.get(d, d) for d in dists} == WEB - {"starlette"}  # starlette comes with fastapi


def test_no_import_circle_inside_the_core():
    cycles = _cycles(_graph())
    assert not cycles, "import circles (each a set of modules that import each other):\n" + "\n".join(
        " <-> ".join(c) for c in cycles)


# the layers of "parameters -> plant -> engine <- controller", lowest first; a module imports only from its own
# layer or one below. A module of none of them (the helpers: maglev.texts, maglev.jsonable, maglev.memo,
# maglev._kernel_cache, maglev.analysis, maglev.linear, maglev.measurements, maglev.controls) is not checked.
LAYERS = [
    ("parameters", ("maglev.errors", "maglev.config", "maglev.law", "maglev.lawbuild")),
    ("plant", ("maglev.plant", "maglev.specht", "maglev.elias")),
    ("controller", ("maglev.design",)),  # the designs, less the checks above the engine (ABOVE_ENGINE)
    ("engine", ("maglev.engine",)),
    ("reports", ("maglev.report", "maglev.design.pabst_paper", "maglev.design.as_built")),
    ("worksheets", ("maglev.labs", "maglev.cli")),
]
#: design modules that run or mirror the engine: the paper check (its Table 3 runs the engine) and the loop
#: as the engine runs it; they are above the engine although they live in maglev/design/
ABOVE_ENGINE = ("maglev.design.pabst_paper", "maglev.design.as_built")
#: edges that go down the arrows, named with why and until when; the list only shrinks
KNOWN = {
    # r(0) of the reference profile (initial.x = "reference"): the profile lives in the engine's njit helpers;
    # it moves below the configuration once the staircase reference of issue 31 has landed there
    ("maglev.config", "maglev.engine.common"),
}


def _layer(mod: str) -> int | None:
    best = None
    for i, (_, prefixes) in enumerate(LAYERS):
        for p in prefixes:
            if (mod == p or mod.startswith(p + ".")) and (best is None or len(p) > best[1]):
                best = (i, len(p))
    return None if best is None else best[0]


def test_data_flows_one_way():
    graph = _graph()
    wrong = []
    for src, targets in graph.items():
        ls = _layer(src)
        for dst in targets:
            ld = _layer(dst)
            if ls is None or ld is None or ld <= ls or (src, dst) in KNOWN:
                continue
            wrong.append(f"{src} ({LAYERS[ls][0]}) imports {dst} ({LAYERS[ld][0]})")
    assert not wrong, "\n".join(sorted(wrong))
    assert all(dst in graph.get(src, ()) for src, dst in KNOWN), "a KNOWN edge is gone: take it off the list"
    for mod in ABOVE_ENGINE:
        assert _layer(mod) == 4


def _viser_private_names() -> set[str]:
    """The private names viser's own source defines (read, not imported)."""
    spec = importlib.util.find_spec("viser")
    if spec is None or spec.origin is None:
        pytest.skip("viser (the web extra) is not installed")
    names = set()
    for f in Path(spec.origin).parent.rglob("*.py"):
        for n in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name) and n.value.id == "self":
                name = n.attr
            elif isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                name = n.name
            else:
                continue
            if name.startswith("_") and not name.startswith("__"):
                names.add(name)
    return names


def _private_uses(path: Path, private: set[str]) -> list[str]:
    """``viser._x`` modules imported, and viser's private attribute names read or set on another object than
    ``self``/``cls`` (``obj._impl``, ``getattr(obj, "_impl")``)."""
    out = []
    for n in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(n, ast.Import):
            out += [f"{n.lineno}: import {a.name}" for a in n.names
                    if a.name.split(".")[0] == "viser" and any(p.startswith("_") for p in a.name.split(".")[1:])]
        elif isinstance(n, ast.ImportFrom) and (n.module or "").split(".")[0] == "viser":
            parts = (n.module or "").split(".")[1:] + [a.name for a in n.names]
            if any(p.startswith("_") and not p.startswith("__") for p in parts):
                out.append(f"{n.lineno}: from {n.module} import {', '.join(a.name for a in n.names)}")
        elif isinstance(n, ast.Attribute) and n.attr in private and not (
                isinstance(n.value, ast.Name) and n.value.id in ("self", "cls")):
            out.append(f"{n.lineno}: {ast.unparse(n)}")
        elif (isinstance(n, ast.Call) and isinstance(n.func, (ast.Name, ast.Attribute))
              and (n.func.id if isinstance(n.func, ast.Name) else n.func.attr) in ("getattr", "setattr", "hasattr",
                                                                                    "__setattr__", "delattr")
              and len(n.args) >= 2 and isinstance(n.args[1], ast.Constant) and n.args[1].value in private):
            out.append(f"{n.lineno}: {ast.unparse(n)}")
    return out


def test_viser_compat_alone_touches_visers_internals():
    private = _viser_private_names()
    compat = ROOT / "app" / "live" / "viser_compat.py"
    found = {}
    for f in sorted((ROOT / "app").rglob("*.py")) + sorted((ROOT / "maglev").rglob("*.py")):
        uses = _private_uses(f, private)
        if uses and f != compat:
            found[str(f.relative_to(ROOT))] = uses
    assert not found, found
    assert _private_uses(compat, private), "viser_compat.py touches no internal: the check would see nothing"


def test_the_checks_see_what_they_look_for(tmp_path):
    """The graph finds a circle made by an import inside a function, and a private use in each of its forms."""
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    f = tmp_path / "x.py"
    f.write_text("from viser import _messages\nimport viser._gui_api\n"
                 "def f(h):\n    h._impl.removed = 1\n    return getattr(h, '_impl', None), self._impl\n")
    uses = _private_uses(f, {"_impl"})
    assert len(uses) == 4, uses
