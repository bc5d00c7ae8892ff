"""The architecture, enforced: kernels/ is pure Taichi, and no layer imports one above it.

Layers, bottom to top: ``kernels`` (Taichi only); ``errors``, ``backend``; ``ocean`` (readers, the
plane, the flow); ``search`` (the physics and the engine); ``config`` (schema, scenario,
assembly); ``jobs`` (the CLI verbs) and ``cli``. ``outputs`` (files, figures, videos) reads results
and may use the ocean's plane and the strategy registry, never the physics.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
KERNEL_IMPORTS_ALLOWED = {"taichi", "numpy", "math", "__future__"}

# package -> the tisearch subpackages it must not import
FORBIDDEN = {
    "ocean": {"search", "config", "jobs", "cli"},
    "search": {"config", "jobs", "outputs", "cli"},
    "config": {"jobs", "outputs", "cli"},
    "outputs": {"search", "jobs", "config", "cli"},
}
# imports a layer may make although its layer rule forbids the rest of that subpackage
ALLOWED = {
    ("ocean", "outputs.atomic"),          # the synthetic ocean is written atomically
    ("outputs", "search.strategies"),     # names, labels and colours of the strategies
}


def _imports(path: Path):
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "tisearch":
                for a in node.names:
                    yield f"tisearch.{a.name}"
            else:
                yield node.module


@pytest.mark.parametrize("path", sorted((ROOT / "kernels").glob("*.py")), ids=lambda p: p.name)
def test_kernels_import_only_taichi(path):
    bad = [m for m in _imports(path) if m.split(".")[0] not in KERNEL_IMPORTS_ALLOWED]
    assert not bad, f"kernels/{path.name} imports {bad}: kernels hold Taichi code only"


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_no_layer_imports_one_above(layer):
    bad = []
    for path in sorted((ROOT / "tisearch" / layer).glob("*.py")):
        for mod in _imports(path):
            parts = mod.split(".")
            if parts[0] != "tisearch" or len(parts) < 2:
                continue
            sub = ".".join(parts[1:])
            if parts[1] in FORBIDDEN[layer] and not any(
                    (layer, a) in ALLOWED and (sub == a or sub.startswith(a + ".")) for _, a in ALLOWED):
                bad.append(f"{path.name} -> {mod}")
    assert not bad, f"tisearch/{layer} imports a layer above it: {bad}"


def test_kernels_wired_in_pyproject_not_by_path_hacks():
    init = (ROOT / "tisearch" / "__init__.py").read_text()
    assert "__path__" not in init
    toml = (ROOT / "pyproject.toml").read_text()
    assert '"tisearch.kernels" = "kernels"' in toml
