"""Read ROS 2 parameter files (``node: ros__parameters: ...``) as rcl reads them.

A file holds sections keyed by a node name pattern (``/**``, ``/**/controller``,
``/*/controller``, ``controller``), matched against a node's fully qualified name as
rcl and rclpy match them; all matching sections apply, in the order they first appear
(a later one wins), and ``-p name:=value`` is stored in ``/**`` (docs/parameters.md,
"Parameter files" and "-p overrides the file").  Nested mappings become dotted names
(``hysteresis: {m_r: 5.0}`` → ``hysteresis.m_r``), as rclpy names them.

Every key is checked against :data:`hyst_vsc_ros.params_spec.SPECS` when the file is
loaded: an unknown key (or a key of another node in a node's own section, or an unknown
section) is a :class:`ParamsFileError` naming the section and the closest valid names.
Offline runs (``hyst-vsc simulate`` ...) resolve the sections for the root namespace.
The file is read defensively: at most :data:`MAX_FILE_BYTES`, and within the bounds of
:func:`~hyst_vsc_ros.io.bag.yaml_load.load_bounded` (no alias bomb, no key given twice).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from ..params_spec import NODE_PARAMS, SPECS, closest, is_known, unknown_key_message
from .bag.yaml_load import YamlBoundError, load_bounded

__all__ = [
    "MAX_FILE_BYTES",
    "ParamsFileError",
    "WILDCARD",
    "check_sections",
    "dump_params_file",
    "load_params_file",
    "matches",
    "node_params",
]

WILDCARD = "/**"
#: Largest parameter file read (the shipped ones are 2-4 KB).
MAX_FILE_BYTES = 1 << 20
#: Last token of a section that addresses every node (``/**``, ``/robot1/*`` ...).
_ANY_NODE = ("**", "*")


class ParamsFileError(ValueError):
    """The file is missing, is not a ROS 2 parameter file, or holds an unknown key."""


def _read_yaml(path: Path) -> Any:
    """The document of ``path`` read within the limits of the module docstring."""
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise ParamsFileError(f"{path}: {size:,} bytes; a parameter file may have at most "
                              f"{MAX_FILE_BYTES:,}")
    try:
        return load_bounded(path.read_text(), str(path))
    except YamlBoundError as err:
        raise ParamsFileError(str(err)) from None


def _flatten(prefix: str, tree: Any, out: dict[str, Any], where: str) -> None:
    if isinstance(tree, dict):
        for key, value in tree.items():
            _flatten(f"{prefix}.{key}" if prefix else str(key), value, out, where)
    else:
        if not prefix:
            raise ParamsFileError(f"{where}: ros__parameters must be a mapping")
        out[prefix] = tree


def load_params_file(path: str | Path, *, check: bool = True) -> dict[str, dict[str, Any]]:
    """Sections of a parameter file: ``{section_name: {dotted_name: value}}``.

    Parameters
    ----------
    path : str or Path
    check : bool
        Check every key with :func:`check_sections` (default).

    Raises
    ------
    ParamsFileError
        Missing or unreadable file, not a ROS 2 parameter file, an unknown key.
    """
    path = Path(path)
    try:
        doc = _read_yaml(path)
    except FileNotFoundError:
        raise ParamsFileError(f"{path}: no such parameter file") from None
    except IsADirectoryError:
        raise ParamsFileError(f"{path}: is a directory, not a parameter file") from None
    except (UnicodeDecodeError, OSError) as err:
        raise ParamsFileError(f"{path}: cannot read the parameter file: {err}") from None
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
    if check:
        try:
            check_sections(sections)
        except ParamsFileError as err:
            raise ParamsFileError(f"{path}: {err}") from None
    return sections


def check_sections(sections: dict[str, dict[str, Any]]) -> None:
    """Every section addresses a known node and holds only parameters that node reads.

    A ``/**`` section (or one ending in ``*``) may hold any node's parameter; a section
    of one node (``controller``, ``/**/controller`` ...) only that node's.

    Raises
    ------
    ParamsFileError
        ``unknown parameter 'lamda' in section controller; did you mean 'lambda'?``
    """
    for section, flat in sections.items():
        node = section.rstrip("/").rsplit("/", 1)[-1]
        if node in _ANY_NODE:
            allowed: list[str] = list(SPECS)
        elif node in NODE_PARAMS:
            allowed = list(NODE_PARAMS[node])
        else:
            near = closest(node, NODE_PARAMS)
            hint = ("; did you mean " + " or ".join(f"'{m}'" for m in near) + "?"
                    if near else "")
            raise ParamsFileError(
                f"unknown section {section!r}: its node name must be one of "
                f"{', '.join(NODE_PARAMS)} (or a wildcard: /**){hint}")
        for key in flat:
            if is_known(key, allowed):
                continue
            if key in SPECS:
                readers = [n for n, names in NODE_PARAMS.items() if key in names]
                raise ParamsFileError(
                    f"parameter '{key}' in section {section} is not a parameter of the "
                    f"{node} (read by: {', '.join(readers) or 'no node'}); put it under /**")
            raise ParamsFileError(unknown_key_message(key, section, allowed))


def _pattern(section: str) -> re.Pattern[str]:
    """rcl's match of a section name: ``/**`` any number of tokens, ``/*`` exactly one."""
    name = section if section.startswith("/") else "/" + section
    out = []
    for token in name.strip("/").split("/"):
        if token == "**":
            out.append(r"(/[^/]+)*")
        elif token == "*":
            out.append(r"/[^/]+")
        else:
            out.append("/" + re.escape(token))
    return re.compile("".join(out))


def matches(section: str, fqn: str) -> bool:
    """Does a section named ``section`` apply to the node ``fqn`` (``/robot1/controller``)?"""
    return _pattern(section).fullmatch(fqn) is not None


def node_params(sections: dict[str, dict[str, Any]], node: str,
                namespace: str = "/") -> dict[str, Any]:
    """Effective parameters of ``node`` in ``namespace``, as rclpy gives them.

    Every section matching ``namespace/node`` applies, in file order (a later one wins).
    """
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    fqn = f"{ns}/{node}"
    merged: dict[str, Any] = {}
    for name, flat in sections.items():
        if matches(name, fqn):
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
