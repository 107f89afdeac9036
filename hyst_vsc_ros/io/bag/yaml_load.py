"""YAML read within bounds: no alias bomb, no key given twice, no nesting too deep.

:func:`load_bounded` is ``yaml.safe_load`` for files that come from elsewhere (a bag's
``metadata.yaml``, a parameter file): the document may expand to at most
:data:`MAX_NODES` YAML nodes once every alias is expanded (refused before it is built),
and a key given twice in one mapping is an error instead of the last one silently
winning.  A broken bound raises :class:`YamlBoundError` (a ``ValueError``).
"""

from __future__ import annotations

from typing import Any

import yaml

__all__ = ["MAX_NODES", "YamlBoundError", "load_bounded"]

#: Most YAML nodes (scalars, sequences, mappings) a file may expand to, aliases counted
#: as copies of what they name.
MAX_NODES = 100_000


class YamlBoundError(ValueError):
    """The document breaks a bound of :func:`load_bounded` (the message names it)."""


class _Loader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a key given twice in one mapping."""

    name = "<yaml>"

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue  # '<<: *base' merges; its keys may be overridden
            key = self.construct_object(key_node, deep=True)
            try:
                duplicate = key in seen
                seen.add(key)
            except TypeError:  # an unhashable key: SafeLoader's own error follows
                continue
            if duplicate:
                raise YamlBoundError(
                    f"{self.name}: duplicate key {key!r} at line "
                    f"{key_node.start_mark.line + 1} (the mapping starts at line "
                    f"{node.start_mark.line + 1}); a key may be given once")
        return super().construct_mapping(node, deep)


def _expanded_size(root: yaml.Node | None, limit: int) -> int:
    """YAML nodes of ``root`` with every alias expanded; ValueError beyond ``limit`` or
    on an alias that contains itself.  Linear in the composed graph (memoised)."""
    if root is None:
        return 0
    size: dict[int, int] = {}
    active: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        if isinstance(node, yaml.ScalarNode):
            size[key] = 1
            continue
        children = ([c for pair in node.value for c in pair]
                    if isinstance(node, yaml.MappingNode) else list(node.value))
        if done:
            active.discard(key)
            size[key] = 1 + sum(size[id(c)] for c in children)
            if size[key] > limit:
                raise ValueError(f"expands to more than {limit:,} YAML nodes (aliases "
                                 f"counted as copies); a configuration file is far smaller")
            continue
        if key in size:
            continue
        if key in active:
            raise ValueError("an alias refers to a node that contains it")
        active.add(key)
        stack.append((node, True))
        for child in children:
            if id(child) in active:
                raise ValueError("an alias refers to a node that contains it")
            if id(child) not in size:
                stack.append((child, False))
    return size[id(root)]


def load_bounded(text: str, name: str = "<yaml>", max_nodes: int = MAX_NODES) -> Any:
    """``yaml.safe_load(text)`` within bounds: at most ``max_nodes`` nodes with aliases
    expanded, no key twice in a mapping, no nesting beyond Python's recursion limit.

    Raises
    ------
    YamlBoundError
        A bound is exceeded (the message starts with ``name``).
    yaml.YAMLError
        The text is not YAML.
    """
    loader = _Loader(text)
    loader.name = name
    try:
        node = loader.get_single_node()
        try:
            _expanded_size(node, max_nodes)
        except ValueError as err:
            raise YamlBoundError(f"{name}: {err}") from None
        return loader.construct_document(node) if node is not None else None
    except RecursionError:
        raise YamlBoundError(f"{name}: nested too deeply") from None
    finally:
        loader.dispose()
