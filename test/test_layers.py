"""The numerical layers point one way: core imports nothing of the package above it,
studies nothing above studies (read from the source with ast, nothing is imported)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "hyst_vsc_ros"
# what each layer may import from the package besides itself
ALLOWED = {
    "core": set(),
    "studies": {"core", "experiment", "offline", "io", "params_spec", "topics", "progress",
                "__init__"},
}


def _imported_parts(path: Path) -> set[str]:
    """The first component under hyst_vsc_ros of every module ``path`` imports."""
    here = path.relative_to(PACKAGE).parts[:-1]
    parts = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - node.level + 1]
                names = [*base, *(node.module or "").split(".")] if node.module else list(base)
                names = [n for n in names if n]
                if not names:  # "from .. import experiment"
                    parts |= {a.name.split(".")[0] for a in node.names}
                    continue
                parts.add(names[0])
            elif node.module and node.module.startswith("hyst_vsc_ros."):
                parts.add(node.module.split(".")[1])
        elif isinstance(node, ast.Import):
            parts |= {a.name.split(".")[1] for a in node.names
                      if a.name.startswith("hyst_vsc_ros.")}
    return parts


@pytest.mark.parametrize("layer", sorted(ALLOWED))
def test_a_layer_imports_nothing_above_it(layer):
    wrong = {}
    for path in sorted((PACKAGE / layer).glob("*.py")):
        up = _imported_parts(path) - ALLOWED[layer] - {layer}
        if up:
            wrong[path.name] = sorted(up)
    assert wrong == {}


def test_the_reader_sees_an_upward_import():
    """The check itself: relative imports one and two levels up are both found."""
    assert "core" in _imported_parts(PACKAGE / "core" / "simulate.py")
    assert {"core", "experiment", "offline"} <= _imported_parts(PACKAGE / "studies" / "certify.py")
