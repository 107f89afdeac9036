"""One MCAP file of a bag: what it holds (:class:`FileScan`) and how a chunk is read.

Both ways of reading a file share this module: through its summary and indexes
(:mod:`.index`) and record by record when the summary is missing or damaged
(:mod:`.recovery`).  A message travels between them as a :data:`RawMessage`,
``(channel, log_time_ns, publish_time_ns, cdr_bytes)``; decoding is :mod:`.cdr`'s job.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from operator import itemgetter
from pathlib import Path

import lz4.frame
import zstandard
from mcap.records import Channel, Chunk, ChunkIndex, Schema

from .errors import BagError

#: The eight bytes an MCAP file starts and ends with.
MAGIC = b"\x89MCAP0\r\n"
#: Opcode byte of an MCAP message record.
MESSAGE_OPCODE = 0x05

#: A message as the file readers yield it: (channel, log time, publish time, CDR bytes).
RawMessage = tuple[Channel, int, int, bytes]


@dataclass
class FileScan:
    """What one MCAP file holds, learned when the bag is opened.

    Attributes
    ----------
    path : Path
        The file.
    indexed : bool
        True if its summary is usable and messages are found through its chunk indexes;
        False if it is read record by record (recovered, or written without chunks).
    profile : str
        The MCAP header profile (``"ros2"`` for a ROS 2 bag).
    schemas, channels : dict
        By id, as the file declares them.
    counts : dict of int to int
        Channel id → number of readable messages.
    metadata : list of (str, dict)
        The MCAP metadata records, in file order.
    start_ns, end_ns : int or None
        Earliest and latest log time of the readable messages.
    recovered : bool
        True if the summary was missing or damaged.
    note : str
        For a recovered file: where reading stopped and why.
    chunk_indexes : list of ChunkIndex
        Indexed files only: the summary's chunk indexes.
    intact_records : int
        Files read record by record only: the number of data-section records (a chunk
        counts as one) that read back intact; reading messages stops after them.
    """

    path: Path
    indexed: bool
    profile: str = ""
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    metadata: list[tuple[str, dict[str, str]]] = field(default_factory=list)
    start_ns: int | None = None
    end_ns: int | None = None
    recovered: bool = False
    note: str = ""
    chunk_indexes: list[ChunkIndex] = field(default_factory=list)
    intact_records: int = 0

    @property
    def message_count(self) -> int:
        """Readable messages in the file, all channels."""
        return sum(self.counts.values())

    def channel_ids(self, topics: set[str] | None) -> set[int]:
        """Ids of the channels that carry ``topics`` (all channels for None)."""
        return {cid for cid, ch in self.channels.items() if topics is None or ch.topic in topics}


def time_window(start_ns: int | None, end_ns: int | None) -> tuple[int, int]:
    """``(lo, hi)`` such that a message is wanted when ``lo <= log_time < hi``."""
    return (-1 if start_ns is None else start_ns), (2**64 if end_ns is None else end_ns)


def decompress_chunk(chunk: Chunk) -> bytes:
    """The chunk's records, checked against its size and CRC (when it has one).

    Raises
    ------
    BagError
        The compression is not one MCAP defines.
    ValueError
        The size or the CRC does not match (the chunk is damaged).
    """
    if chunk.compression == "zstd":
        data = zstandard.ZstdDecompressor().decompress(
            chunk.data, max_output_size=chunk.uncompressed_size
        )
    elif chunk.compression == "lz4":
        data = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise BagError(f"unsupported chunk compression {chunk.compression!r}")
    if len(data) != chunk.uncompressed_size:
        raise ValueError(
            f"chunk holds {len(data)} bytes, its header says {chunk.uncompressed_size}"
        )
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch")
    return data


def chunk_messages(
    data: bytes, channels: dict[int, Channel], channel_ids: set[int], lo: int, hi: int
) -> Iterator[RawMessage]:
    """The wanted messages of a decompressed chunk, sorted by log time (stable).

    Only the record headers are parsed up front; payloads are cut out as they are yielded,
    so a large chunk does not stall the consumer.
    """
    spans = []
    unpack = struct.unpack_from
    pos, size = 0, len(data)
    while pos < size:
        opcode = data[pos]
        (length,) = unpack("<Q", data, pos + 1)
        body, pos = pos + 9, pos + 9 + length
        if pos > size:
            raise ValueError("record runs past the end of its chunk")
        if opcode == MESSAGE_OPCODE:
            cid, _seq, log_time, publish_time = unpack("<HIQQ", data, body)
            if cid in channel_ids and lo <= log_time < hi:
                spans.append((log_time, publish_time, cid, body + 22, pos))
    times = [span[0] for span in spans]
    if times != sorted(times):
        spans.sort(key=itemgetter(0))
    for log_time, publish_time, cid, start, end in spans:
        yield channels[cid], log_time, publish_time, data[start:end]


def validate_scan(scan: FileScan) -> None:
    """Check that a scanned file is a ROS 2 bag: profile, encodings, declared channels.

    Raises
    ------
    BagError
        Naming the file and the first rule it breaks.
    """
    path = scan.path
    if scan.profile != "ros2":
        raise BagError(f"{path}: MCAP profile is {scan.profile!r}; a ROS 2 bag has profile 'ros2'")
    for channel in scan.channels.values():
        if channel.message_encoding != "cdr":
            raise BagError(
                f"{path}: topic {channel.topic} has message encoding "
                f"{channel.message_encoding!r}; a ROS 2 bag uses 'cdr'"
            )
        schema = scan.schemas.get(channel.schema_id)
        if schema is None:
            raise BagError(f"{path}: topic {channel.topic} has no schema (message type)")
        if schema.encoding not in ("ros2msg", "ros2idl", ""):
            raise BagError(
                f"{path}: schema {schema.name} has encoding {schema.encoding!r}; "
                "a ROS 2 bag uses 'ros2msg' or 'ros2idl'"
            )
    unknown = sorted(set(scan.counts) - set(scan.channels))
    if unknown:
        raise BagError(f"{path}: messages on undeclared channel id(s) {unknown}")
