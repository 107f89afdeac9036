"""ROS 2 messages without ROS: definitions, CDR decoding, and messages built from mappings.

Reading: :func:`build_typestore` registers the message definitions a bag carries in its
own schemas (so bags of custom types read without their packages installed), and
:func:`decode_cdr` turns one message's CDR bytes into a rosbags message.  Trailing bytes
after a message's last field are ignored, as ROS does: ``rclpy.serialization.
serialize_message`` (rmw_fastrtps) returns buffers padded to its size estimate, which
rosbags' strict ``Typestore.deserialize_cdr`` would reject.

Writing: :func:`build_message` turns a mapping (or any object with the fields as
attributes) into a rosbags message that the typestore serializes to CDR.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from mcap.records import Schema
from rosbags.serde import SerdeError
from rosbags.typesys import (
    Stores,
    TypesysError,
    get_types_from_idl,
    get_types_from_msg,
    get_typestore,
)
from rosbags.typesys.base import Nodetype

from .errors import BagError

__all__ = ["build_message", "build_typestore", "decode_cdr"]

# rosbag2 joins a type's definition and its dependencies' with this line between them.
_DEFINITION_SEPARATOR = "=" * 80 + "\n"
_DECODE_ERRORS = (struct.error, ValueError, IndexError, SerdeError)
_DTYPES = {
    "bool": np.bool_,
    "byte": np.uint8,
    "char": np.uint8,
    "int8": np.int8,
    "uint8": np.uint8,
    "int16": np.int16,
    "uint16": np.uint16,
    "int32": np.int32,
    "uint32": np.uint32,
    "int64": np.int64,
    "uint64": np.uint64,
    "float32": np.float32,
    "float64": np.float64,
}


# ---------------------------------------------------------------------- reading
def build_typestore(schemas: Iterable[tuple[Path, Schema]]) -> Any:
    """A typestore holding the definitions the bag's own schemas carry.

    Parameters
    ----------
    schemas : iterable of (Path, Schema)
        Each schema with the file it comes from (for messages); the first schema of a
        name wins.  Schemas without a definition text fall back to ROS 2 Jazzy's.

    Raises
    ------
    BagError
        A definition does not parse, or two definitions contradict each other.
    """
    by_name: dict[str, tuple[Path, Schema]] = {}
    files: list[Path] = []
    for path, schema in schemas:
        by_name.setdefault(schema.name, (path, schema))
        if path not in files:
            files.append(path)
    types: dict[str, Any] = {}
    fallback: list[str] = []
    for name, (path, schema) in by_name.items():
        try:
            text = schema.data.decode("utf-8")
            if not text.strip():
                fallback.append(name)
            elif schema.encoding == "ros2idl":
                types.update(_types_from_idl(text))
            else:
                types.update(get_types_from_msg(text, name))
        except (UnicodeDecodeError, TypesysError) as err:
            raise BagError(f"{path}: cannot parse the definition of {name}: {err}") from err
    store = get_typestore(Stores.EMPTY)
    if fallback:
        types = {**_with_dependencies(get_typestore(Stores.ROS2_JAZZY), fallback), **types}
    try:
        store.register(types)
    except TypesysError as err:
        names = ", ".join(str(path) for path in files)
        raise BagError(f"{names}: inconsistent message definitions: {err}") from err
    return store


def decode_cdr(
    typestore: Any, msgtype: str, data: bytes, *, path: Path, topic: str, log_time_ns: int
) -> Any:
    """Decode one message's CDR bytes (with their 4-byte encapsulation header).

    Parameters
    ----------
    typestore : rosbags Typestore
        From :func:`build_typestore`.
    msgtype : str
        E.g. ``"std_msgs/msg/Float64"``.
    data : bytes
        The serialized message.
    path, topic, log_time_ns
        Where the message comes from, for error messages.

    Raises
    ------
    BagError
        The bytes are not CDR, the type has no definition, or the bytes do not decode.
    """
    if len(data) < 4 or data[0] != 0 or data[1] > 1:
        raise BagError(
            f"{path}: message on {topic} at {log_time_ns} ns is not CDR "
            f"(encapsulation header {bytes(data[:4]).hex()})"
        )
    try:
        msgdef = typestore.get_msgdef(msgtype)
        func = msgdef.deserialize_cdr_le if data[1] else msgdef.deserialize_cdr_be
        decoded, _end = func(memoryview(data)[4:], 0, msgdef.cls, typestore)
    except KeyError:
        raise BagError(f"{path}: no definition of {msgtype} for topic {topic}") from None
    except _DECODE_ERRORS as err:
        raise BagError(
            f"{path}: cannot decode {msgtype} on {topic} at {log_time_ns} ns: {err}"
        ) from err
    return decoded


def _types_from_idl(text: str) -> dict[str, Any]:
    types: dict[str, Any] = {}
    if text.startswith(_DEFINITION_SEPARATOR + "IDL: "):
        for section in text.split(_DEFINITION_SEPARATOR)[1:]:
            _hdr, idl = section.split("\n", 1)
            types.update(get_types_from_idl(idl))
    else:
        types.update(get_types_from_idl(text))
    return types


def _with_dependencies(store: Any, names: list[str]) -> dict[str, Any]:
    """The field definitions of ``names`` in ``store`` and of every type they use."""
    out: dict[str, Any] = {}
    stack = list(names)
    while stack:
        name = stack.pop()
        if name in out or name not in store.fielddefs:
            continue
        out[name] = store.fielddefs[name]
        for _fname, desc in store.fielddefs[name][1]:
            while desc[0] in (Nodetype.ARRAY, Nodetype.SEQUENCE):
                desc = desc[1][0]
            if desc[0] == Nodetype.NAME:
                stack.append(desc[1])
    return out


# ---------------------------------------------------------------------- writing
def build_message(typestore: Any, msgtype: str, value: Any) -> Any:
    """Build a rosbags message of type ``msgtype`` from a mapping or message object.

    Every field is normalized to what the rosbags CDR serializer needs: numeric arrays
    become numpy arrays of the exact field dtype (rosbags writes their raw bytes, so a
    wrong dtype would silently corrupt the message), nested mappings become messages,
    and missing fields take ROS defaults.

    Parameters
    ----------
    typestore : rosbags Typestore
        Holds the definition of ``msgtype`` and its dependencies.
    msgtype : str
        E.g. ``"sensor_msgs/msg/JointState"``.
    value : mapping or object
        Field values by key or by attribute.

    Returns
    -------
    object
        An instance of ``typestore.types[msgtype]``.
    """
    try:
        _consts, fields = typestore.fielddefs[msgtype]
    except KeyError:
        raise BagError(f"unknown message type {msgtype!r}") from None
    names = [fname for fname, _ in fields]
    if isinstance(value, Mapping):
        unknown = set(value) - set(names)
        if unknown:
            raise BagError(f"{msgtype} has no field(s) {sorted(unknown)}; its fields are {names}")
        get = value.get
    else:

        def get(key: str, default: Any = None) -> Any:
            return getattr(value, key, default)

    kwargs = {}
    for fname, desc in fields:
        kwargs[fname] = _field_value(typestore, desc, get(fname, None), f"{msgtype}.{fname}")
    return typestore.types[msgtype](**kwargs)


def _field_value(typestore: Any, desc: tuple[Any, Any], value: Any, where: str) -> Any:
    """One field (described by rosbags' ``desc``) from a user value or None (default)."""
    kind, detail = desc
    if kind == Nodetype.BASE:
        return _base_value(detail[0], value, where)
    if kind == Nodetype.NAME:
        return build_message(typestore, detail, {} if value is None else value)
    (subkind, subdetail), length = detail
    fixed = kind == Nodetype.ARRAY
    if subkind == Nodetype.BASE and subdetail[0] != "string":
        dtype = _DTYPES[subdetail[0]]
        if value is None:
            arr = np.zeros(length, dtype) if fixed else np.empty(0, dtype)
        else:
            arr = np.ascontiguousarray(value, dtype=dtype)
            if arr.ndim != 1:
                raise BagError(f"{where} must be one-dimensional, got shape {arr.shape}")
        items: Any = arr
    elif value is None:
        count = length if fixed else 0
        items = [_field_value(typestore, (subkind, subdetail), None, where) for _ in range(count)]
    else:
        items = [_field_value(typestore, (subkind, subdetail), v, where) for v in value]
    n = len(items)
    if fixed and n != length:
        raise BagError(f"{where} needs exactly {length} elements, got {n}")
    if not fixed and length and n > length:
        raise BagError(f"{where} holds at most {length} elements, got {n}")
    return items


def _base_value(typ: str, value: Any, where: str) -> Any:
    """A field of primitive type ``typ`` from a user value or None (default)."""
    if typ == "string" or typ == "wstring":
        if value is None:
            return ""
        if not isinstance(value, str):
            raise BagError(f"{where} must be str, got {type(value).__name__}")
        return value
    if typ == "bool":
        return False if value is None else bool(value)
    if typ in ("float32", "float64"):
        return 0.0 if value is None else float(value)
    return 0 if value is None else int(value)
