"""The house rules, checked by walking the source (no imports executed).

* no import circle inside ``atmos_jax`` or ``fitting`` (module-level and
  function-level imports alike; ``TYPE_CHECKING`` blocks excluded);
* no private name (``_x``) imported from another module, and no private
  attribute of another object read or written (``obj._x``) outside
  ``self`` / ``cls``;
* ``fitting``, ``examples`` and ``benchmarks`` use only the public faces
  (``atmos_jax.X``, ``fitting.X``), never a private module of another package;
* no implementation module over the size limit (one concept per module).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("atmos_jax", "fitting")
CONSUMERS = ("examples", "benchmarks")
MAX_LINES = 450


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _files(*tops: str) -> list[Path]:
    out = []
    for top in tops:
        out.extend(sorted((ROOT / top).rglob("*.py")))
    return out


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST):
    """Every Import / ImportFrom node outside ``if TYPE_CHECKING:`` blocks."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and _is_type_checking(node):
            stack.extend(node.orelse)
            continue
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        stack.extend(ast.iter_child_nodes(node))


def _resolve(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = module.split(".")
    if not is_package:
        base = base[:-1]
    if node.level > 1:
        base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _parse(path: Path):
    return ast.parse(path.read_text(), filename=str(path))


def _graph(package: str) -> dict[str, set[str]]:
    known = {_module_name(p) for p in _files(package)}
    edges: dict[str, set[str]] = {m: set() for m in known}
    for path in _files(package):
        mod = _module_name(path)
        is_pkg = path.name == "__init__.py"
        for node in _imports(_parse(path)):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                base = _resolve(mod, is_pkg, node)
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
            for t in targets:
                while t and t not in known:
                    t = t.rpartition(".")[0]
                if t and t != mod and t.split(".")[0] == package:
                    edges[mod].add(t)
    return edges


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    found, state = [], {}

    def visit(node, path):
        state[node] = 1
        path.append(node)
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == 1:
                found.append(path[path.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, path)
        path.pop()
        state[node] = 2

    for n in sorted(edges):
        if n not in state:
            visit(n, [])
    return found


@pytest.mark.parametrize("package", PACKAGES)
def test_no_import_circles(package):
    edges = _graph(package)
    # a package's __init__ is its public face: submodules reaching it lazily is fine only if
    # __init__ itself imports nothing eagerly that leads back
    cycles = _cycles(edges)
    assert not cycles, "import circles: " + "; ".join(" -> ".join(c) for c in cycles)


def _defined_here(tree) -> set[str]:
    """Names a module defines itself (functions, classes, assignments, attributes it sets)."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            out.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign, ast.AugAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for t in targets:
                for sub in ast.walk(t):
                    if isinstance(sub, ast.Name):
                        out.add(sub.id)
                    elif (isinstance(sub, ast.Attribute) and isinstance(sub.value, ast.Name)
                          and sub.value.id in ("self", "cls")):
                        out.add(sub.attr)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value.isidentifier():
            out.add(node.value)   # object.__setattr__(self, "_x", ...) in frozen modules
    return out


def _violations(paths, own_package_ok: bool):
    bad = []
    for path in paths:
        mod = _module_name(path)
        top = mod.split(".")[0]
        tree = _parse(path)
        for node in _imports(tree):
            where = f"{path.relative_to(ROOT)}:{node.lineno}"
            if isinstance(node, ast.ImportFrom):
                base = _resolve(mod, path.name == "__init__.py", node)
                for alias in node.names:
                    if _private(alias.name):
                        bad.append(f"{where}: imports private name {alias.name} from {base}")
                mods = [base]
            else:
                mods = [a.name for a in node.names]
            for m in mods:
                parts = m.split(".")
                if parts[0] in PACKAGES and any(_private(p) for p in parts[1:]):
                    if not (own_package_ok and parts[0] == top):
                        bad.append(f"{where}: reaches into private module {m}")
        own = _defined_here(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and _private(node.attr) and node.attr not in own:
                owner = node.value
                if isinstance(owner, ast.Name) and owner.id in ("self", "cls"):
                    continue
                bad.append(f"{path.relative_to(ROOT)}:{node.lineno}: uses private attribute .{node.attr}")
    return sorted(set(bad))


def test_packages_use_only_public_names_across_modules():
    bad = _violations(_files(*PACKAGES), own_package_ok=True)
    assert not bad, "\n".join(bad)


def test_examples_and_benchmarks_use_only_public_faces():
    bad = _violations(_files(*CONSUMERS), own_package_ok=False)
    # benchmarks/ is itself a package: its own private helpers are its business
    bad = [b for b in bad if "reaches into private module benchmarks." not in b]
    assert not bad, "\n".join(bad)


def test_modules_stay_small():
    big = [f"{p.relative_to(ROOT)} ({n} lines)" for p in _files(*PACKAGES)
           if (n := len(p.read_text().splitlines())) > MAX_LINES]
    assert not big, "split by concept: " + ", ".join(big)


def test_public_face_lists_agree():
    """Each package's lazy export table and its TYPE_CHECKING block name the same things."""
    for package in PACKAGES:
        tree = _parse(ROOT / package / "__init__.py")
        exported, typed = set(), set()
        for node in ast.walk(tree):
            targets = node.targets if isinstance(node, ast.Assign) else [getattr(node, "target", None)]
            if isinstance(node, (ast.Assign, ast.AnnAssign)) and any(
                    isinstance(t, ast.Name) and t.id == "_EXPORTS" for t in targets):
                value = ast.literal_eval(node.value)
                for key, names in value.items():
                    exported.update([key] if isinstance(names, str) else names)
            if isinstance(node, ast.If) and _is_type_checking(node):
                for sub in ast.walk(node):
                    if isinstance(sub, ast.ImportFrom):
                        typed.update(a.asname or a.name for a in sub.names)
        assert exported, f"{package}/__init__.py has no _EXPORTS table"
        assert exported == typed, f"{package}: _EXPORTS and TYPE_CHECKING differ: {sorted(exported ^ typed)}"
