"""package.xml declares only rosdep keys checked by hand in the public index, and all we import.

``rosdep install --from-paths src`` fails on a key the index does not define, so every
key of ``package.xml`` must be one of :data:`CHECKED`: each entry names the file of the
public ros/rosdistro repository where it was looked up and what that file says for it
(checked 2026-12-15 against ros/rosdistro at commit 8468e88ccd52, committed 2026-08-22).
A new key fails this test until it is checked the same way and added here.
Imports guarded by ``try: ... except ImportError`` are optional extras (setup.py
``extras_require``: dask) or have a fallback (numba, a runtime dependency all the same).
"""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: key -> (file of ros/rosdistro, what it holds for the key)
CHECKED: dict[str, tuple[str, str]] = {
    "rclpy": ("jazzy/distribution.yaml", "repository rclpy (one package), release 7.1.11-1"),
    "std_msgs": ("jazzy/distribution.yaml", "package of repository common_interfaces"),
    "sensor_msgs": ("jazzy/distribution.yaml", "package of repository common_interfaces"),
    "std_srvs": ("jazzy/distribution.yaml", "package of repository common_interfaces"),
    "rcl_interfaces": ("jazzy/distribution.yaml", "package of repository rcl_interfaces"),
    "builtin_interfaces": ("jazzy/distribution.yaml", "package of repository rcl_interfaces"),
    "rosgraph_msgs": ("jazzy/distribution.yaml", "package of repository rcl_interfaces"),
    "ament_index_python": ("jazzy/distribution.yaml", "package of repository ament_index"),
    "launch": ("jazzy/distribution.yaml", "package of repository launch"),
    "launch_ros": ("jazzy/distribution.yaml", "package of repository launch_ros"),
    "python3-numpy": ("rosdep/python.yaml", "ubuntu: [python3-numpy]"),
    "python3-numba": ("rosdep/python.yaml", "debian: [python3-numba], ubuntu: [python3-numba]"),
    "python3-yaml": ("rosdep/python.yaml", "ubuntu: [python3-yaml]"),
    "python3-matplotlib": ("rosdep/python.yaml", "ubuntu: [python3-matplotlib]"),
    "python3-scipy": ("rosdep/python.yaml", "ubuntu: [python3-scipy]"),
    "mcap-ros2-support": ("rosdep/python.yaml",
                          "ubuntu: pip: packages: [mcap-ros2-support] (requires mcap, "
                          "which requires lz4 and zstandard)"),
    "python3-rosbags-pip": ("rosdep/python.yaml", "ubuntu: pip: packages: [rosbags]"),
    "python3-pytest": ("rosdep/python.yaml", "ubuntu: [python3-pytest]"),
    "python3-hypothesis": ("rosdep/python.yaml", "ubuntu: [python3-hypothesis]"),
}

#: Keys looked up and NOT defined by rosdep/python.yaml or rosdep/base.yaml.
ABSENT = frozenset({"python3-mcap", "python3-zstandard", "python3-lz4", "python3-rosbags"})

#: Top-level module imported at run time -> the key that installs it.
IMPORT_KEYS: dict[str, str] = {
    "rclpy": "rclpy", "std_msgs": "std_msgs", "sensor_msgs": "sensor_msgs",
    "std_srvs": "std_srvs", "rcl_interfaces": "rcl_interfaces",
    "builtin_interfaces": "builtin_interfaces", "rosgraph_msgs": "rosgraph_msgs",
    "ament_index_python": "ament_index_python", "launch": "launch", "launch_ros": "launch_ros",
    "numpy": "python3-numpy", "numba": "python3-numba", "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib", "scipy": "python3-scipy",
    "mcap": "mcap-ros2-support", "lz4": "mcap-ros2-support", "zstandard": "mcap-ros2-support",
    "rosbags": "python3-rosbags-pip",
}
TEST_IMPORT_KEYS: dict[str, str] = {"pytest": "python3-pytest",
                                    "hypothesis": "python3-hypothesis"}


def _keys(tags: tuple[str, ...]) -> set[str]:
    root = ET.parse(ROOT / "package.xml").getroot()
    return {el.text.strip() for tag in tags for el in root.iter(tag)}


def _catches_import_error(handler: ast.ExceptHandler) -> bool:
    names = handler.type.elts if isinstance(handler.type, ast.Tuple) else [handler.type]
    return any(isinstance(n, ast.Name) and n.id in ("ImportError", "ModuleNotFoundError")
               for n in names)


def _optional(tree: ast.AST) -> set[int]:
    """ids of the nodes inside a ``try`` whose handlers catch ImportError."""
    out: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Try) and any(_catches_import_error(h) for h in node.handlers):
            out |= {id(sub) for stmt in node.body for sub in ast.walk(stmt)}
    return out


def _imports(paths: list[Path]) -> set[str]:
    """Top-level modules imported by ``paths`` (also inside functions; not the optional
    ones guarded by ``except ImportError``)."""
    out: set[str] = set()
    for path in paths:
        tree = ast.parse(path.read_text(), str(path))
        optional = _optional(tree)
        for node in ast.walk(tree):
            if id(node) in optional:
                continue
            if isinstance(node, ast.Import):
                out |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                out.add(node.module.split(".")[0])
    return out


def _third_party(mods: set[str], own: set[str]) -> set[str]:
    return {m for m in mods if m not in sys.stdlib_module_names and m not in own}


def test_every_package_xml_key_was_checked_in_the_public_index():
    keys = _keys(("depend", "exec_depend", "build_depend", "test_depend", "buildtool_depend"))
    unchecked = keys - set(CHECKED)
    assert not unchecked, f"check these keys in ros/rosdistro and add them to CHECKED: " \
                          f"{sorted(unchecked)}"
    assert not keys & ABSENT


def test_every_runtime_import_is_covered_by_an_exec_key():
    exec_keys = _keys(("depend", "exec_depend"))
    mods = _third_party(_imports(sorted((ROOT / "hyst_vsc_ros").rglob("*.py")) +
                                 sorted((ROOT / "launch").glob("*.py"))), {"hyst_vsc_ros"})
    assert mods, "no imports found"
    missing = {m for m in mods if IMPORT_KEYS.get(m) not in exec_keys}
    assert not missing, f"imports without a rosdep key: {sorted(missing)}"


def test_every_test_import_is_covered_by_a_key():
    keys = _keys(("depend", "exec_depend", "test_depend"))
    own = {"hyst_vsc_ros", "ros_helpers", "reference", "helpers"}
    mods = _third_party(_imports(sorted((ROOT / "test").glob("*.py"))), own)
    known = {**IMPORT_KEYS, **TEST_IMPORT_KEYS}
    missing = {m for m in mods if known.get(m) not in keys}
    assert not missing, f"test imports without a rosdep key: {sorted(missing)}"
