"""Package layering: ``ekt`` imports nothing of ours (nor Taichi), ``render`` never imports the
driver, and the import graph of the three packages, lazy imports (inside functions) included,
has no cycle.  Checked on the sources (every import statement) and in fresh interpreters."""

import ast
import os
import subprocess
import sys

import pytest

ROOT = os.path.join(os.path.dirname(__file__), "..")
PACKAGES = ("ekt", "render", "taichi_shear")
DRIVER = {"taichi_shear.simulation", "taichi_shear.runner", "taichi_shear.engine",
          "taichi_shear.sweep", "taichi_shear.cli", "taichi_shear.bench", "taichi_shear.viewer"}


def modules():
    for pkg in PACKAGES:
        for name in sorted(os.listdir(os.path.join(ROOT, pkg))):
            if name.endswith(".py"):
                mod = pkg if name == "__init__.py" else f"{pkg}.{name[:-3]}"
                yield mod, os.path.join(ROOT, pkg, name)


def imports_of(mod: str, path: str) -> set[str]:
    """Every module of ours that ``mod`` imports, at any depth of its code."""
    tree = ast.parse(open(path).read())
    pkg = mod.split(".")[0] if not path.endswith("__init__.py") else mod
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = f"{pkg}.{base}" if base else pkg
            names = [base] + [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        out |= {n for n in names if n.split(".")[0] in PACKAGES + ("taichi",)}
    known = dict(modules())
    return {n for n in out if n in known or n == "taichi" or n.split(".")[0] == "taichi"}


GRAPH = {mod: imports_of(mod, path) for mod, path in modules()}


def test_ekt_imports_nothing_of_ours_nor_taichi():
    for mod, deps in GRAPH.items():
        if mod.startswith("ekt"):
            bad = {d for d in deps if not d.startswith("ekt")}
            assert not bad, f"{mod} imports {bad}"


def test_render_never_imports_the_driver():
    for mod, deps in GRAPH.items():
        if mod.startswith("render"):
            assert not deps & DRIVER, f"{mod} imports {deps & DRIVER}"


def test_the_import_graph_has_no_cycle():
    ours = {m: {d for d in deps if d in GRAPH and d != m} for m, deps in GRAPH.items()}
    state: dict[str, int] = {}

    def visit(m, path):
        if state.get(m) == 1:
            raise AssertionError("import cycle: " + " -> ".join(path + [m]))
        if state.get(m) == 2:
            return
        state[m] = 1
        for d in sorted(ours[m]):
            if d.startswith(m + ".") or m.startswith(d + "."):
                continue  # a package and its own submodules
            visit(d, path + [m])
        state[m] = 2

    for m in sorted(ours):
        visit(m, [])


@pytest.mark.parametrize("mod, forbidden", [
    ("ekt", ("taichi_shear", "render", "taichi")), ("ekt.cli", ("taichi_shear", "render", "taichi")),
    ("render.plots", ("taichi_shear",)), ("render.views", tuple(DRIVER)),
    ("render.movie", tuple(DRIVER)), ("taichi_shear", ("render",)),
    ("taichi_shear.runner", ("render",)),
])
def test_a_fresh_import_loads_only_what_it_should(mod, forbidden):
    """What a fresh interpreter holds after importing ``mod``: none of ``forbidden`` (packages,
    or the driver's modules)."""
    code = (f"import sys, {mod}; print(sorted({{k for k in sys.modules}} & "
            f"{{f for f in {set(forbidden)!r}}} | {{k.split('.')[0] for k in sys.modules}} & "
            f"{set(forbidden)!r}))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "[]", (mod, r.stdout)
