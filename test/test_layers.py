"""The package's layers point one way, and no modules import each other in a circle.

Read from the source with ``ast`` (nothing is imported), every import counted, the ones
inside functions too.  :data:`LAYERS` is the table of the README's "Where things are": a
part may import only parts of a lower layer (and itself).  The checks are run on a copy
of the package with an upward import and a circle put in, and must find both.  Also:
each package's ``__init__`` docstring names all its modules, and no module docstring is
over :data:`MAX_DOCSTRING_LINES` lines (checked against a copy with one a line over).
"""

from __future__ import annotations

import ast
import shutil
from collections.abc import Iterable
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "hyst_vsc_ros"
#: The parts of the package (a module belongs to the longest that prefixes its dotted
#: name), lowest layer first.  ``__init__`` is the package's own ``__init__.py``.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("__init__",),
    ("core", "io.bag", "progress", "distributed"),
    ("params_spec", "topics"),
    ("experiment",),
    ("io",),
    ("offline", "argtypes"),
    ("studies", "nodes"),
    ("plotting",),
    ("commands",),
    ("cli",),
)
RANK = {part: rank for rank, parts in enumerate(LAYERS) for part in parts}


def modules(root: Path) -> dict[str, Path]:
    """Dotted name under the package (``core.laws``, ``io.bag`` for a package) -> file."""
    found = {}
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        found[".".join(parts) or "__init__"] = path
    return found


def _targets(name: str, path: Path, known: dict[str, Path]) -> Iterable[str]:
    """The package's modules that one file imports (``name`` is its dotted name)."""
    here = [] if name == "__init__" else name.split(".")
    package = here if path.name == "__init__.py" else here[:-1]

    def module(parts: list[str]) -> str:
        return ".".join(parts) or "__init__"

    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("hyst_vsc_ros."):
                    yield module(alias.name.split(".")[1:])
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
            elif (node.module or "").split(".")[0] == "hyst_vsc_ros":
                base = []
            else:
                continue
            parts = [*base, *(p for p in (node.module or "").split(".") if p)]
            if not node.level:
                parts = parts[1:]
            for alias in node.names:  # "from . import runlog": the module runlog
                sub = module([*parts, alias.name])
                yield sub if sub in known else module(parts)


def import_graph(root: Path = PACKAGE) -> dict[str, set[str]]:
    """Module -> the package's modules it imports (itself left out)."""
    known = modules(root)
    return {name: set(_targets(name, path, known)) - {name} for name, path in known.items()}


def part(name: str) -> str:
    """The part of :data:`LAYERS` a module belongs to ('' for none)."""
    pieces = name.split(".")
    for n in range(len(pieces), 0, -1):
        if ".".join(pieces[:n]) in RANK:
            return ".".join(pieces[:n])
    return ""


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    """``a -> b`` for each import of a part of the same or a higher layer."""
    wrong = []
    for a, targets in sorted(graph.items()):
        for b in sorted(targets):
            pa, pb = part(a), part(b)
            if pa != pb and RANK[pb] >= RANK[pa]:
                wrong.append(f"{a} -> {b}")
    return wrong


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected groups of two or more modules (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                found.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_every_module_has_a_place_in_the_layers():
    assert [name for name in import_graph() if not part(name)] == []


def test_no_import_points_up_a_layer():
    assert upward_imports(import_graph()) == []


def test_no_modules_import_each_other_in_a_circle():
    assert circles(import_graph()) == []


def test_the_bag_format_knows_nothing_of_the_package():
    graph = import_graph()
    assert {b for a, targets in graph.items() if part(a) == "io.bag"
            for b in targets if part(b) != "io.bag"} == set()


def test_the_reader_sees_relative_absolute_and_lazy_imports():
    graph = import_graph()
    assert {"core.control_step", "core.laws", "experiment", "__init__"} <= graph["io.runlog"]
    assert "offline" in graph["studies.certify"]  # "from .. import offline" style included
    assert "io.bag" in graph["nodes.recorder_node"]
    assert "io.yaml_config" in graph["argtypes"]  # imported inside a function


def test_the_checks_find_an_upward_import_and_a_circle(tmp_path):
    """A copy of the package with both faults put in: each check names its fault."""
    copy = tmp_path / "hyst_vsc_ros"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    with (copy / "core" / "metrics.py").open("a") as f:
        f.write("\n\ndef _late():\n    from .. import cli  # noqa\n")
    with (copy / "io" / "pairing.py").open("a") as f:
        f.write("\nfrom . import runlog  # noqa\n")
    graph = import_graph(copy)
    assert upward_imports(graph) == ["core.metrics -> cli"]
    assert circles(graph) == [["io.pairing", "io.runlog"]]


#: The most lines a module docstring may have: the detail goes to docs/*.md, and the
#: docstring cites the section.
MAX_DOCSTRING_LINES = 25


def long_docstrings(root: Path = PACKAGE) -> dict[str, int]:
    """Module (path under ``root``) -> lines of its docstring, for each one over the limit."""
    found = {}
    for path in sorted(root.rglob("*.py")):
        doc = ast.get_docstring(ast.parse(path.read_text()), clean=False) or ""
        if len(doc.splitlines()) > MAX_DOCSTRING_LINES:
            found[str(path.relative_to(root))] = len(doc.splitlines())
    return found


def test_every_module_docstring_is_short():
    assert long_docstrings() == {}


def test_the_docstring_check_finds_a_long_one(tmp_path):
    """A copy with one docstring at the limit and one a line over: only the second is named."""
    copy = tmp_path / "hyst_vsc_ros"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    for name, lines in (("metrics.py", MAX_DOCSTRING_LINES), ("laws.py", MAX_DOCSTRING_LINES + 1)):
        path = copy / "core" / name
        body = ast.parse(path.read_text()).body[0]
        assert isinstance(body, ast.Expr) and isinstance(body.value.value, str), name
        text = path.read_text().splitlines(keepends=True)
        doc = "\n".join(f"line {i}" for i in range(lines))
        path.write_text(f'"""{doc}"""\n' + "".join(text[body.end_lineno:]))
    assert long_docstrings(copy) == {str(Path("core", "laws.py")): MAX_DOCSTRING_LINES + 1}


def test_each_package_map_lists_every_module():
    """The ``__init__`` docstring of each package names each of its modules and folders."""
    unlisted = {}
    for init in sorted(PACKAGE.rglob("__init__.py")):
        doc = ast.get_docstring(ast.parse(init.read_text())) or ""
        words = set(doc.replace("/", " ").replace(",", " ").replace(":", " ").split())
        here = [p.stem for p in init.parent.glob("*.py") if p.name != "__init__.py"]
        here += [p.name for p in init.parent.iterdir() if (p / "__init__.py").is_file()]
        missing = sorted(n for n in here if n not in words)
        if missing:
            unlisted[str(init.relative_to(PACKAGE))] = missing
    assert unlisted == {}
