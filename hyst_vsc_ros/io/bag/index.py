"""Reading a complete MCAP file through its summary: footer, chunk indexes, message indexes.

:func:`scan_indexed` learns what the file holds from its summary (schemas, channels,
statistics, chunk indexes) after checking the footer and the summary CRC;
:func:`indexed_messages` then reads only the chunks that hold wanted messages, one chunk
(or one group of chunks whose time ranges overlap) in memory at a time, in log-time order.
Damage raises one of :data:`~.errors.PARSE_ERRORS`, and the caller falls back to
:mod:`.recovery`.
"""

from __future__ import annotations

import heapq
import struct
import zlib
from collections.abc import Iterator
from operator import itemgetter
from pathlib import Path
from typing import IO

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.reader import SeekingReader
from mcap.records import Chunk, ChunkIndex

from .errors import PARSE_ERRORS, BagError
from .mcap_file import (
    MAGIC,
    MESSAGE_OPCODE,
    FileScan,
    RawMessage,
    chunk_messages,
    decompress_chunk,
    time_window,
)

#: Bytes of the footer record: opcode, length, summary_start, summary_offset_start, crc.
FOOTER_RECORD = 1 + 8 + 20
_MESSAGE_INDEX_OPCODE = 0x07


def has_footer(f: IO[bytes], size: int) -> bool:
    """True if the file ends with a well-formed footer whose offsets lie inside the file."""
    if size < 2 * len(MAGIC) + FOOTER_RECORD:
        return False
    footer_start = size - FOOTER_RECORD - len(MAGIC)
    f.seek(footer_start)
    tail = f.read(FOOTER_RECORD + len(MAGIC))
    opcode_and_length = b"\x02" + (20).to_bytes(8, "little")
    if not (tail.endswith(MAGIC) and tail.startswith(opcode_and_length)):
        return False
    summary_start, offsets_start = struct.unpack_from("<QQ", tail, 9)
    return summary_start < footer_start and offsets_start < footer_start


def scan_indexed(f: IO[bytes], path: Path, size: int) -> FileScan | None:
    """Read the summary; None if there is none to use.  Damage raises ``PARSE_ERRORS``."""
    _check_summary_crc(f, size)
    f.seek(0)
    reader = SeekingReader(f, validate_crcs=True)
    header = reader.get_header()
    summary = reader.get_summary()
    if summary is None or summary.statistics is None:
        return None
    if summary.statistics.message_count and not summary.chunk_indexes:
        return None  # unchunked file: messages are found by reading it through
    data_end = size - FOOTER_RECORD - len(MAGIC)
    for index in summary.chunk_indexes:
        if index.chunk_start_offset + index.chunk_length > data_end:
            raise ValueError(f"chunk index points past the data ({index.chunk_start_offset})")
    for index in summary.metadata_indexes:
        if index.offset + index.length > data_end:
            raise ValueError(f"metadata index points past the data ({index.offset})")
    stats = summary.statistics
    scan = FileScan(
        path=path,
        indexed=True,
        profile=header.profile,
        schemas=dict(summary.schemas),
        channels=dict(summary.channels),
        counts={cid: n for cid, n in stats.channel_message_counts.items() if n},
        metadata=[(m.name, dict(m.metadata)) for m in reader.iter_metadata()],
        chunk_indexes=list(summary.chunk_indexes),
    )
    if stats.message_count:
        scan.start_ns, scan.end_ns = stats.message_start_time, stats.message_end_time
    return scan


def _check_summary_crc(f: IO[bytes], size: int) -> None:
    """Verify the footer's summary CRC (when the writer set one, as ours does)."""
    footer_start = size - FOOTER_RECORD - len(MAGIC)
    f.seek(footer_start)
    footer = f.read(FOOTER_RECORD)
    summary_start, _offsets, crc = struct.unpack_from("<QQI", footer, 9)
    if crc == 0:
        return
    start = summary_start or footer_start
    f.seek(start)
    computed = zlib.crc32(footer[:-4], zlib.crc32(f.read(footer_start - start)))
    if computed != crc:
        raise ValueError("summary CRC mismatch")


def indexed_messages(
    scan: FileScan, topics: set[str] | None, start_ns: int | None, end_ns: int | None
) -> Iterator[RawMessage]:
    """Messages of a file with a summary, in log-time order, one chunk in memory at a time
    (chunks whose time ranges overlap are merged)."""
    channel_ids = scan.channel_ids(topics)
    lo, hi = time_window(start_ns, end_ns)
    chunks = [
        c
        for c in scan.chunk_indexes
        if c.message_end_time >= lo
        and c.message_start_time < hi
        and (not c.message_index_offsets or channel_ids.intersection(c.message_index_offsets))
    ]
    chunks.sort(key=lambda c: (c.message_start_time, c.chunk_start_offset))
    with scan.path.open("rb") as f:
        try:
            for group in _overlapping(chunks):
                parts = [_indexed_chunk(f, scan, c, channel_ids, lo, hi) for c in group]
                if len(parts) == 1:
                    yield from parts[0]
                else:
                    yield from heapq.merge(*parts, key=itemgetter(1))
        except (*PARSE_ERRORS, OSError) as err:
            raise BagError(f"{scan.path}: damaged data while reading messages: {err}") from err


def _overlapping(chunks: list[ChunkIndex]) -> Iterator[list[ChunkIndex]]:
    """Group chunks (sorted by start time) whose time ranges overlap or touch."""
    group: list[ChunkIndex] = []
    end = -1
    for chunk in chunks:
        if group and chunk.message_start_time > end:
            yield group
            group = []
        group.append(chunk)
        end = max(end, chunk.message_end_time)
    if group:
        yield group


def _indexed_chunk(
    f: IO[bytes], scan: FileScan, index: ChunkIndex, channel_ids: set[int], lo: int, hi: int
) -> Iterator[RawMessage]:
    """The wanted messages of one chunk in log-time order.

    The order comes from the chunk's message indexes (vectorized), so the messages are
    cut out one at a time as they are yielded; without usable indexes every record header
    is parsed first.  All file reads happen before the first message is yielded.
    """
    f.seek(index.chunk_start_offset + 1 + 8)
    data = decompress_chunk(Chunk.read(ReadDataStream(f)))
    order = _index_order(f, index, channel_ids, lo, hi, len(data))
    if order is None:
        yield from chunk_messages(data, scan.channels, channel_ids, lo, hi)
        return
    channels = scan.channels
    unpack = struct.unpack_from
    for offset in order:
        (length,) = unpack("<Q", data, offset + 1)
        cid, _seq, log_time, publish_time = unpack("<HIQQ", data, offset + 9)
        end = offset + 9 + length
        if data[offset] != MESSAGE_OPCODE or cid not in channel_ids or end > len(data):
            raise ValueError(f"message index points at a bad record (offset {offset})")
        yield channels[cid], log_time, publish_time, data[offset + 31 : end]


def _index_order(
    f: IO[bytes], index: ChunkIndex, channel_ids: set[int], lo: int, hi: int, data_size: int
) -> list[int] | None:
    """Offsets in the chunk of the wanted messages, sorted by (log time, offset), read from
    its message index records; None if they are absent or do not add up."""
    if not index.message_index_offsets or not index.message_index_length:
        return None
    base = index.chunk_start_offset + index.chunk_length
    f.seek(base)
    block = f.read(index.message_index_length)
    if len(block) != index.message_index_length:
        return None
    times, offsets = [], []
    for cid, position in index.message_index_offsets.items():
        if cid not in channel_ids:
            continue
        rel = position - base
        if rel < 0 or rel + 15 > len(block) or block[rel] != _MESSAGE_INDEX_OPCODE:
            return None
        (length,) = struct.unpack_from("<Q", block, rel + 1)
        channel_id, size = struct.unpack_from("<HI", block, rel + 9)
        if channel_id != cid or size % 16 or length != 6 + size or rel + 15 + size > len(block):
            return None
        pairs = np.frombuffer(block, dtype="<u8", count=size // 8, offset=rel + 15)
        times.append(pairs[0::2])
        offsets.append(pairs[1::2])
    if not times:
        return []
    t = np.concatenate(times)
    o = np.concatenate(offsets)
    wanted = np.ones(t.shape, dtype=bool)
    if lo > 0:
        wanted &= t >= np.uint64(lo)
    if hi < 2**64:
        wanted &= t < np.uint64(hi)
    t, o = t[wanted], o[wanted]
    if o.size and int(o.max()) + 31 > data_size:
        return None
    return o[np.lexsort((o, t))].tolist()
