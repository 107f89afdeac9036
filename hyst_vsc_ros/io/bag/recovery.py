"""Reading an MCAP file record by record: files left by a killed writer, or without chunks.

When a file has no usable summary (no footer because the writer was killed, or a damaged
summary), :func:`scan_sequential` reads it from the start with mcap's
:class:`~mcap.stream_reader.StreamReader`, keeping every record and chunk that is complete
and intact and stopping cleanly at the first one that is not.  It remembers how many
records read back intact, and :func:`sequential_messages` later reads exactly those, so a
file that is still growing yields the same messages it had when the bag was opened.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import IO, Any

from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from .errors import PARSE_ERRORS, BagError
from .mcap_file import FileScan, RawMessage, chunk_messages, decompress_chunk, time_window


def scan_sequential(f: IO[bytes], path: Path, size: int, note: str) -> FileScan:
    """Learn what a file holds by reading its data section up to the first damage.

    Parameters
    ----------
    f : binary file
        The open file.
    path : Path
        Its name, for messages.
    size : int
        Its size in bytes.
    note : str
        Why the summary is not used (starts the recovery note), or ``""`` for a file
        that simply has no chunk index.

    Returns
    -------
    FileScan
        ``recovered`` is True when ``note`` is set or the file ends in damage.

    Raises
    ------
    BagError
        The header is damaged, or no complete chunk precedes the damage.
    """
    scan = FileScan(path=path, indexed=False)
    f.seek(0)
    good_end = 0
    chunks = 0
    try:
        for is_chunk, records in _records_chunks_opened(f, size):
            if scan.intact_records == 0 and not (
                len(records) == 1 and isinstance(records[0], Header)
            ):
                raise BagError(f"{path}: the first MCAP record is not a header")
            for record in records:
                _add_record(scan, record)
            scan.intact_records += 1
            chunks += is_chunk
            good_end = f.tell()
    except BagError:
        raise
    except PARSE_ERRORS as err:
        reason = f"{type(err).__name__}: {err}" if str(err) else type(err).__name__
        if scan.intact_records == 0:
            raise BagError(
                f"{path}: truncated or corrupt MCAP header ({size} bytes; {reason})"
            ) from None
        if scan.message_count == 0:
            raise BagError(
                f"{path}: truncated or corrupt after byte {good_end} of {size}, before any "
                f"complete chunk; no messages to recover ({reason})"
            ) from None
        if good_end == size:
            rest = "nothing follows the last complete record"
        else:
            rest = f"the last {size - good_end} bytes are a cut-short or damaged record ({reason})"
        scan.recovered = True
        scan.note = (
            f"{path}: {note}recovered {scan.message_count} messages from {chunks} complete "
            f"chunks (bytes 0..{good_end} of {size}); {rest}"
        )
        return scan
    if note:  # the data section is complete, only its index is missing or damaged
        scan.recovered = True
        scan.note = f"{path}: {note}data section complete, {scan.message_count} messages"
    return scan


def sequential_messages(
    scan: FileScan, topics: set[str] | None, start_ns: int | None, end_ns: int | None
) -> Iterator[RawMessage]:
    """Messages of a file read without its summary, up to the extent found when it was
    opened: file order, each chunk sorted by log time."""
    channel_ids = scan.channel_ids(topics)
    lo, hi = time_window(start_ns, end_ns)
    with scan.path.open("rb") as f:
        records = _data_records(f, os.fstat(f.fileno()).st_size)
        for _ in range(scan.intact_records):
            try:
                record = next(records)
                if isinstance(record, Chunk):
                    data = decompress_chunk(record)
                    yield from chunk_messages(data, scan.channels, channel_ids, lo, hi)
                elif (
                    isinstance(record, Message)
                    and record.channel_id in channel_ids
                    and lo <= record.log_time < hi
                ):
                    channel = scan.channels[record.channel_id]
                    yield channel, record.log_time, record.publish_time, record.data
            except (StopIteration, *PARSE_ERRORS) as err:
                raise BagError(f"{scan.path}: changed since it was opened ({err!r})") from None


def _data_records(f: IO[bytes], size: int) -> Iterator[Any]:
    """The data section's records in file order, chunks not opened.  Ends at the data end
    record (the summary after it only repeats what came before) or the footer; damage
    raises one of ``PARSE_ERRORS``."""
    for record in StreamReader(f, emit_chunks=True, record_size_limit=size).records:
        if isinstance(record, DataEnd | Footer):
            return
        yield record


def _records_chunks_opened(f: IO[bytes], size: int) -> Iterator[tuple[bool, list[Any]]]:
    """:func:`_data_records` as ``(is_chunk, records)``: a chunk's content as one list,
    any other record as a one-element list."""
    for record in _data_records(f, size):
        if isinstance(record, Chunk):
            plain = replace(
                record, compression="", data=decompress_chunk(record), uncompressed_crc=0
            )
            yield True, breakup_chunk(plain, validate_crc=False)
        else:
            yield False, [record]


def _add_record(scan: FileScan, record: Any) -> None:
    """Add what one record declares or counts to the scan."""
    if isinstance(record, Header):
        scan.profile = record.profile
    elif isinstance(record, Schema):
        scan.schemas[record.id] = record
    elif isinstance(record, Channel):
        scan.channels[record.id] = record
    elif isinstance(record, Metadata):
        scan.metadata.append((record.name, dict(record.metadata)))
    elif isinstance(record, Message):
        scan.counts[record.channel_id] = scan.counts.get(record.channel_id, 0) + 1
        t = record.log_time
        scan.start_ns = t if scan.start_ns is None else min(scan.start_ns, t)
        scan.end_ns = t if scan.end_ns is None else max(scan.end_ns, t)
