"""The add-on's layers, read from its imports (AST, nothing run): no cycle, nothing imports upwards.

Every import counts, lazy ones inside functions too: a lazy import is still a dependency.
"""

import ast
from pathlib import Path

from ..conftest import REPO

PACKAGE = "zzavatar_addon"

# Bottom to top. A module may import modules of its own unit and of units on lower rows only:
# units on one row are independent of each other. A unit is a module-name prefix below the
# package ("" is the package's own __init__); a module belongs to the longest prefix it has.
LAYERS = (
    ("core",),                           # formats, skeleton maths, errors
    ("motion", "kinect", "prepare"),     # samples, solvers, filters; the Kinect v1 USB driver; mesh to joints
    ("takes", "tracker", "kinect.emulator", "vmc"),   # takes on disk; depth -> skeleton; the emulated Kinect; VMC over OSC
    ("sources",),                        # pose sources: files, the Kinect with its tracker
    ("session",),                        # the live session, pipelines from settings, offline solving
    ("blender",),                        # data-blocks, operators, panels
    ("",),                               # register() and unregister()
    ("cli", "kinect.cli"),               # the command lines
    ("__main__",),                       # python -m zzavatar_addon
    ("evaluation",),                     # the tracker's evaluation tools: nothing imports them
)
BLENDER_MODULES = ("bpy", "bpy_extras", "mathutils", "gpu", "gpu_extras", "bmesh")
# Only these units may import Blender's modules at all (the command lines lazily, inside bpy).
USES_BLENDER = ("blender", "cli")


def _modules():
    """{module name: path} of every module of the add-on."""
    root = REPO / PACKAGE
    found = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(REPO).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        found[".".join(parts)] = path
    return found


def _imports(name, path, modules):
    """(imported name, line) of every import in a module: add-on modules by full name, others by top name."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(base + ([node.module] if node.module else []))
            else:
                base = node.module
            for a in node.names:
                sub = f"{base}.{a.name}"
                out.append((sub if sub in modules else base, node.lineno))
    return out


def _graph():
    """Edges (importer, imported, line) between add-on modules, and every import by top-level name."""
    modules = _modules()
    edges, tops = [], []
    for name, path in modules.items():
        for target, line in _imports(name, path, modules):
            if target.split(".")[0] == PACKAGE:
                while target not in modules and "." in target:   # a name taken from a package's module
                    target = target.rpartition(".")[0]
                if target != name:
                    edges.append((name, target, line))
            else:
                tops.append((name, target.split(".")[0], line))
    return modules, sorted(set(edges)), sorted(set(tops))


def _unit(module):
    """The layer unit a module belongs to (the longest prefix listed in LAYERS), or None."""
    inner = module[len(PACKAGE) + 1:] if module != PACKAGE else ""
    best = None
    for row in LAYERS:
        for unit in row:
            if inner == unit or (unit and inner.startswith(unit + ".")):
                if best is None or len(unit) > len(best):
                    best = unit
    return best


def _rank(unit):
    return next(i for i, row in enumerate(LAYERS) if unit in row)


def _where(modules, name, line):
    return f"{modules[name].relative_to(REPO)}:{line}"


def _cycles(names, edges):
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    succ = {n: sorted({b for a, b, _ in edges if a == n}) for n in names}
    index, low, on_stack, stack, found = {}, {}, set(), [], []
    counter = 0
    for start in names:
        if start in index:
            continue
        work = [(start, 0)]
        while work:
            node, i = work.pop()
            if i == 0:
                index[node] = low[node] = counter
                counter += 1
                stack.append(node)
                on_stack.add(node)
            for k in range(i, len(succ[node])):
                nxt = succ[node][k]
                if nxt not in index:
                    work.append((node, k + 1))
                    work.append((nxt, 0))
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            else:
                if low[node] == index[node]:
                    component = []
                    while True:
                        m = stack.pop()
                        on_stack.discard(m)
                        component.append(m)
                        if m == node:
                            break
                    if len(component) > 1:
                        found.append(sorted(component))
                if work:
                    parent = work[-1][0]
                    low[parent] = min(low[parent], low[node])
    return found


def test_every_module_has_a_layer():
    modules, _, _ = _graph()
    unplaced = sorted(m for m in modules if _unit(m) is None)
    assert not unplaced, f"modules in no layer (add their package to LAYERS): {unplaced}"


def test_no_import_cycle():
    modules, edges, _ = _graph()
    cycles = _cycles(list(modules), edges)
    detail = ["; ".join(f"{a} -> {b} ({_where(modules, a, line)})" for a, b, line in edges
                        if a in c and b in c) for c in cycles]
    assert not cycles, "import cycles:\n" + "\n".join(detail)


def test_no_import_goes_up_or_sideways():
    modules, edges, _ = _graph()
    bad = []
    for a, b, line in edges:
        ua, ub = _unit(a), _unit(b)
        if ua is None or ub is None or ua == ub:
            continue
        if _rank(ub) >= _rank(ua):
            side = "sideways" if _rank(ub) == _rank(ua) else "upwards"
            bad.append(f"{_where(modules, a, line)}: {a} imports {b} ({side}: '{ua}' -> '{ub}')")
    assert not bad, "imports against the layers:\n" + "\n".join(bad)


def test_blender_is_imported_only_by_the_blender_layer_and_the_command_lines():
    modules, _, tops = _graph()
    bad = [f"{_where(modules, m, line)}: {m} imports {top}" for m, top, line in tops
           if top in BLENDER_MODULES and _unit(m) not in USES_BLENDER]
    assert not bad, "\n".join(bad)


def test_the_add_on_imports_nothing_of_the_repository_outside_it():
    """An installed extension holds only the package: tests, scripts or tools beside it are not there."""
    modules, _, tops = _graph()
    beside = {p.name for p in REPO.iterdir() if p.name != PACKAGE
              and ((p / "__init__.py").exists() or p.suffix == ".py")}
    beside |= {p.stem for p in REPO.glob("*.py")}
    bad = [f"{_where(modules, m, line)}: {m} imports {top}" for m, top, line in tops if top in beside]
    assert not bad, "\n".join(bad)


def test_the_walk_sees_the_imports_it_guards(tmp_path):
    """The walker itself: relative, absolute, lazy and package-level imports are all edges."""
    mods = {"zzavatar_addon.a.x": tmp_path / "x.py", "zzavatar_addon.b": tmp_path / "__init__.py",
            "zzavatar_addon.b.y": tmp_path / "y.py", "zzavatar_addon.a.z": tmp_path / "z.py"}
    mods["zzavatar_addon.a.x"].write_text(
        "from ..b import y\nfrom ..b import name\nimport zzavatar_addon.b.y\n"
        "def f():\n    from . import z\n")
    got = sorted(_imports("zzavatar_addon.a.x", mods["zzavatar_addon.a.x"], mods), key=lambda x: x[1])
    assert got == [("zzavatar_addon.b.y", 1), ("zzavatar_addon.b", 2), ("zzavatar_addon.b.y", 3),
                   ("zzavatar_addon.a.z", 5)]
    assert _cycles(["p", "q", "r"], [("p", "q", 1), ("q", "r", 1), ("r", "p", 1)]) == [["p", "q", "r"]]
    assert _cycles(["p", "q"], [("p", "q", 1)]) == []
    assert _unit("zzavatar_addon.kinect.emulator.bus") == "kinect.emulator"
    assert _unit("zzavatar_addon.kinect.iso") == "kinect"
    assert _unit("zzavatar_addon") == ""
