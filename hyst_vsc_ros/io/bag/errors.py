"""The errors of the bag modules: :class:`BagError`, and what a damaged file raises inside mcap.

Every problem with a bag, when writing or reading, reaches the caller as a
:class:`BagError` whose message names the file or topic and the rule that was broken.
"""

from __future__ import annotations

import struct

import zstandard
from mcap.exceptions import McapError

__all__ = ["PARSE_ERRORS", "BagError"]


class BagError(ValueError):
    """A bag cannot be written or read as asked; the message names the file or topic."""


#: What parsing a damaged or truncated MCAP file raises inside the mcap library; the bag
#: modules turn these into :class:`BagError` or into a recovered read.
PARSE_ERRORS: tuple[type[BaseException], ...] = (
    McapError,
    struct.error,
    ValueError,
    RuntimeError,
    EOFError,
    OverflowError,
    MemoryError,
    zstandard.ZstdError,
)
