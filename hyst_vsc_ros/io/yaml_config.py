"""Read ROS 2 parameter files (``node: ros__parameters: ...``) into flat dicts.

A file may hold a ``/**`` section (parameters for every node) and one section per
node (``plant``, ``actuator``, ``controller``; a leading ``/`` or a namespace is
allowed).  Nested mappings become dotted names (``hysteresis: {m_r: 5.0}`` →
``hysteresis.m_r``), exactly as rclpy names them.  The node's own section overrides
``/**``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

__all__ = ["ParamsFileError", "load_params_file", "node_params", "dump_params_file"]

WILDCARD = "/**"


class ParamsFileError(ValueError):
    """The file is missing or is not a ROS 2 parameter file."""


def _flatten(prefix: str, tree: Any, out: dict[str, Any], where: str) -> None:
    if isinstance(tree, dict):
        for key, value in tree.items():
            _flatten(f"{prefix}.{key}" if prefix else str(key), value, out, where)
    else:
        if not prefix:
            raise ParamsFileError(f"{where}: ros__parameters must be a mapping")
        out[prefix] = tree


def load_params_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """Sections of a parameter file: ``{section_name: {dotted_name: value}}``."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ParamsFileError(f"{path}: no such parameter file") from None
    except yaml.YAMLError as err:
        raise ParamsFileError(f"{path}: not valid YAML: {err}") from None
    if not isinstance(doc, dict):
        raise ParamsFileError(f"{path}: expected a mapping of node names to ros__parameters")
    sections: dict[str, dict[str, Any]] = {}
    for name, body in doc.items():
        if not isinstance(body, dict) or "ros__parameters" not in body:
            raise ParamsFileError(
                f"{path}: section {name!r} has no 'ros__parameters' key (ROS 2 format is "
                f"'node_name: {{ros__parameters: {{...}}}}')"
            )
        flat: dict[str, Any] = {}
        _flatten("", body["ros__parameters"], flat, f"{path}: {name}")
        sections[str(name)] = flat
    return sections


def node_params(sections: dict[str, dict[str, Any]], node: str) -> dict[str, Any]:
    """Effective parameters of ``node``: the ``/**`` section overridden by the node's own."""
    merged = dict(sections.get(WILDCARD, {}))
    for name, flat in sections.items():
        if name != WILDCARD and name.strip("/").split("/")[-1] == node:
            merged.update(flat)
    return merged


def _nest(flat: dict[str, Any]) -> dict[str, Any]:
    tree: dict[str, Any] = {}
    for name, value in flat.items():
        parts = name.split(".")
        node = tree
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return tree


def dump_params_file(sections: dict[str, dict[str, Any]]) -> str:
    """The inverse of :func:`load_params_file`: YAML text in ROS 2 format."""
    doc = {name: {"ros__parameters": _nest(flat)} for name, flat in sections.items()}
    return yaml.safe_dump(doc, sort_keys=False)
