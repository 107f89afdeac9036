"""A small block-style YAML emitter laid out as yaml-cpp lays out rosbag2's files.

rosbag2 writes ``metadata.yaml``, the ``serialized_metadata`` record and the
``offered_qos_profiles`` strings with yaml-cpp; :func:`dump_yaml` reproduces that layout
so that bags written here look like bags written by ``ros2 bag record``.  It is
deliberately limited to the types those files contain.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

__all__ = ["dump_yaml"]

_PLAIN = re.compile(r"[A-Za-z_/][A-Za-z0-9_./\-]*")
_YAML11_WORDS = frozenset(
    {"y", "n", "yes", "no", "on", "off", "true", "false", "null", "nan", "inf"}
)


def dump_yaml(data: Any, indent: int = 0) -> str:
    """Emit ``data`` as block-style YAML laid out the way yaml-cpp lays out rosbag2 files.

    Supports dicts with string keys, lists, str, int, float, bool and None.  Nested
    sequences are indented under their key (``key:\\n  - item``), empty containers are
    written ``{}`` / ``[]`` and ``None`` as ``~``.  Strings that a YAML reader could take
    for anything but a plain string are written as escaped double-quoted scalars.

    Parameters
    ----------
    data : dict or list
        The document.
    indent : int
        Number of spaces before every line.

    Returns
    -------
    str
        The YAML text, ending with a newline.
    """
    lines: list[str] = []
    _emit(data, indent, lines)
    return "\n".join(lines) + "\n"


def _emit(data: Any, indent: int, lines: list[str]) -> None:
    """Append the lines of ``data`` (a block or a scalar) indented by ``indent``."""
    pad = " " * indent
    if isinstance(data, Mapping) and data:
        for key, value in data.items():
            if not isinstance(key, str):
                raise TypeError(f"YAML keys must be str, got {key!r}")
            if _is_block(value):
                lines.append(f"{pad}{_scalar(key)}:")
                _emit(value, indent + 2, lines)
            else:
                lines.append(f"{pad}{_scalar(key)}: {_scalar(value)}")
    elif isinstance(data, list | tuple) and data:
        for item in data:
            if isinstance(item, Mapping) and item:
                first = len(lines)
                _emit(item, indent + 2, lines)
                lines[first] = f"{pad}- " + lines[first][indent + 2 :]
            elif _is_block(item):
                raise TypeError("nested YAML sequences are not supported")
            else:
                lines.append(f"{pad}- {_scalar(item)}")
    else:
        lines.append(f"{pad}{_scalar(data)}")


def _is_block(value: Any) -> bool:
    """True for a non-empty mapping or sequence (written on lines of its own)."""
    return isinstance(value, Mapping | list | tuple) and len(value) > 0


def _scalar(value: Any) -> str:
    """The text of one scalar (or of an empty container) on the line of its key."""
    if value is None:
        return "~"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, Mapping):
        return "{}"
    if isinstance(value, list | tuple):
        return "[]"
    if isinstance(value, str):
        if _PLAIN.fullmatch(value) and value.lower() not in _YAML11_WORDS:
            return value
        return _double_quoted(value)
    raise TypeError(f"cannot write {type(value).__name__} to YAML")


def _double_quoted(text: str) -> str:
    """A YAML double-quoted scalar; escapes everything YAML would not keep verbatim."""
    out = ['"']
    for ch in text:
        code = ord(ch)
        if ch in '"\\':
            out.append("\\" + ch)
        elif _printable(code):
            out.append(ch)
        elif code < 0x100:
            out.append(f"\\x{code:02x}")
        elif code < 0x10000:
            out.append(f"\\u{code:04x}")
        else:
            out.append(f"\\U{code:08x}")
    out.append('"')
    return "".join(out)


def _printable(code: int) -> bool:
    """A YAML printable character, minus line breaks (NEL, LS, PS) and the byte-order mark."""
    return (
        0x20 <= code <= 0x7E
        or (0xA0 <= code <= 0xD7FF and code not in (0x2028, 0x2029))
        or (0xE000 <= code <= 0xFFFD and code != 0xFEFF)
        or 0x10000 <= code <= 0x10FFFF
    )
