"""Read ROS 2 MCAP bags without ROS, including files left behind by a killed writer.

:func:`open_bag` takes a bag directory (rosbag2 layout, with or without ``metadata.yaml``)
or a single ``.mcap`` file.  A complete file is read through its summary and indexes; a file
without a usable summary (the writer was killed, so there is no footer) is read record by
record with mcap's :class:`~mcap.stream_reader.StreamReader`, keeping every chunk that is
complete and intact and stopping cleanly at the first one that is not.  Such a reader says
``recovered == True`` and explains where it stopped in :attr:`BagReader.notes`.

Messages are decoded with rosbags' CDR deserializer, using the message definitions stored
in the file itself (the schema of each channel), so bags of custom types read without
their packages installed.  Trailing bytes after a message's last field are ignored, as
ROS does: ``rclpy.serialization.serialize_message`` (rmw_fastrtps) returns buffers padded
to its size estimate, which rosbags' strict ``Typestore.deserialize_cdr`` would reject.

Anything that is not a readable ROS 2 bag raises :class:`BagError` (a ``ValueError``) with a
message naming the file and the problem.
"""

from __future__ import annotations

import heapq
import os
import re
import struct
import zlib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field, replace
from operator import attrgetter, itemgetter
from pathlib import Path, PurePath
from typing import IO, Any, NamedTuple

import lz4.frame
import numpy as np
import yaml
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    Metadata,
    Schema,
)
from mcap.stream_reader import StreamReader, breakup_chunk
from rosbags.serde import SerdeError
from rosbags.typesys import (
    Stores,
    TypesysError,
    get_types_from_idl,
    get_types_from_msg,
    get_typestore,
)
from rosbags.typesys.base import Nodetype

from .bag import BagError
from .qos import QosProfile, qos_profiles_from_yaml

__all__ = ["BagError", "BagMessage", "BagReader", "TopicInfo", "open_bag"]

MAGIC = b"\x89MCAP0\r\n"
_FOOTER_RECORD = 1 + 8 + 20  # opcode, length, summary_start, summary_offset_start, crc
_SECTION = "=" * 80 + "\n"
# What parsing a damaged or truncated MCAP raises inside the mcap library.
_PARSE_ERRORS = (
    McapError,
    struct.error,
    ValueError,
    RuntimeError,
    EOFError,
    OverflowError,
    MemoryError,
    zstandard.ZstdError,
)
_DECODE_ERRORS = (struct.error, ValueError, IndexError, SerdeError)


class TopicInfo(NamedTuple):
    """Type and message count of one topic."""

    msgtype: str
    count: int


class BagMessage(NamedTuple):
    """One message read from a bag."""

    topic: str
    msgtype: str
    log_time_ns: int
    publish_time_ns: int
    message: Any
    """The decoded rosbags message, or the raw CDR bytes with ``raw=True``."""


@dataclass
class _FileScan:
    """What one MCAP file holds, learned when the bag is opened."""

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
    chunk_indexes: list[ChunkIndex] = field(default_factory=list)  # indexed mode
    units: int = 0  # sequential mode: number of data records that read back intact

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())


def open_bag(path: str | os.PathLike[str]) -> BagReader:
    """Open a ROS 2 bag directory or ``.mcap`` file for reading.

    Parameters
    ----------
    path : str or Path
        A bag directory (``metadata.yaml`` optional) or an MCAP file.

    Returns
    -------
    BagReader

    Raises
    ------
    BagError
        The path does not exist or is not a readable ROS 2 MCAP bag.
    """
    return BagReader(path)


class BagReader:
    """Read topics, metadata records and messages of a ROS 2 MCAP bag.

    Parameters
    ----------
    path : str or Path
        See :func:`open_bag`.

    Attributes
    ----------
    path : Path
        As given.
    files : list of Path
        The MCAP files read, in order.
    recovered : bool
        True if some file had no usable summary because it was cut short or damaged,
        and was read only up to its last complete chunk.
    notes : list of str
        One line per recovered file: where reading stopped and why.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.files = _resolve_files(self.path)
        self._scans = [_scan_file(p) for p in self.files]
        self.recovered = any(s.recovered for s in self._scans)
        self.notes = [s.note for s in self._scans if s.note]
        self._typestore: Any = None
        self._topics: dict[str, TopicInfo] = {}
        for scan in self._scans:
            for cid, channel in scan.channels.items():
                msgtype = scan.schemas[channel.schema_id].name
                have = self._topics.get(channel.topic)
                count = scan.counts.get(cid, 0) + (have.count if have else 0)
                self._topics[channel.topic] = TopicInfo(msgtype, count)

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc: object) -> None:
        """Nothing to release: files are opened per call."""

    def __repr__(self) -> str:
        state = ", recovered" if self.recovered else ""
        return f"BagReader({str(self.path)!r}, {self.message_count} messages{state})"

    # ------------------------------------------------------------------ summary
    @property
    def message_count(self) -> int:
        """Number of readable messages, all topics."""
        return sum(s.message_count for s in self._scans)

    @property
    def start_ns(self) -> int | None:
        """Earliest log time, or None for an empty bag."""
        times = [s.start_ns for s in self._scans if s.start_ns is not None]
        return min(times) if times else None

    @property
    def end_ns(self) -> int | None:
        """Latest log time, or None for an empty bag."""
        times = [s.end_ns for s in self._scans if s.end_ns is not None]
        return max(times) if times else None

    def topics(self) -> dict[str, TopicInfo]:
        """Topic name → (message type, readable message count)."""
        return dict(self._topics)

    def offered_qos(self) -> dict[str, list[QosProfile]]:
        """Topic → QoS profiles its publishers offered (channel ``offered_qos_profiles``).

        Available for recovered files too.  A topic recorded without the key maps to ``[]``.
        """
        out: dict[str, list[QosProfile]] = {}
        for scan in self._scans:
            for channel in scan.channels.values():
                if out.get(channel.topic):
                    continue
                text = channel.metadata.get("offered_qos_profiles", "")
                try:
                    out[channel.topic] = qos_profiles_from_yaml(text)
                except (ValueError, TypeError, KeyError, yaml.YAMLError) as err:
                    raise BagError(
                        f"{scan.path}: unreadable offered_qos_profiles of {channel.topic}: {err}"
                    ) from None
        return out

    def metadata(self) -> dict[str, dict[str, str]]:
        """All MCAP metadata records, name → key/value dict (a repeated name: last one)."""
        out: dict[str, dict[str, str]] = {}
        for scan in self._scans:
            for name, data in scan.metadata:
                out[name] = data
        return out

    # ------------------------------------------------------------------ messages
    def messages(
        self,
        topics: Iterable[str] | str | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
        *,
        raw: bool = False,
    ) -> Iterator[BagMessage]:
        """Iterate over messages in log-time order (file after file for a split bag).

        Parameters
        ----------
        topics : str or iterable of str, optional
            Only these topics; default all.
        start_ns, end_ns : int, optional
            Only messages with ``start_ns <= log_time < end_ns``.
        raw : bool
            Yield the CDR bytes instead of decoded messages.

        Yields
        ------
        BagMessage
            ``(topic, msgtype, log_time_ns, publish_time_ns, message)``.  A file without a
            chunk index (recovered, or written unchunked) is read in file order, each
            chunk sorted by log time.

        Raises
        ------
        BagError
            A requested topic is not in the bag, or the data is damaged.
        """
        wanted = self._check_topics(topics)
        for scan in self._scans:
            if scan.indexed:
                source = _indexed_messages(scan, wanted, start_ns, end_ns)
            else:
                source = _sequential_messages(scan, wanted, start_ns, end_ns)
            for channel, log_time, publish_time, data in source:
                msgtype = scan.schemas[channel.schema_id].name
                if raw:
                    payload: Any = data
                else:
                    payload = self._decode(scan.path, channel.topic, msgtype, log_time, data)
                yield BagMessage(channel.topic, msgtype, log_time, publish_time, payload)

    def series(
        self,
        topic: str,
        field_fn: Callable[[Any], Any] | str,
        *,
        start_ns: int | None = None,
        end_ns: int | None = None,
        relative: bool = False,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One topic as numpy arrays, e.g. ``bag.series("/u", "data")``.

        Parameters
        ----------
        topic : str
            The topic.
        field_fn : callable or str
            Maps a decoded message to a number or array; a string is an attribute path
            such as ``"data"`` or ``"header.stamp.sec"``.
        start_ns, end_ns : int, optional
            Time window as in :meth:`messages`.
        relative : bool
            Measure time from the first message of the bag instead of from the epoch.

        Returns
        -------
        t : ndarray of float64, shape (n,)
            Log times in seconds.
        values : ndarray, shape (n, ...)
            ``field_fn`` of each message, stacked.
        """
        fn = attrgetter(field_fn) if isinstance(field_fn, str) else field_fn
        times: list[int] = []
        values: list[Any] = []
        for item in self.messages([topic], start_ns, end_ns):
            times.append(item.log_time_ns)
            values.append(fn(item.message))
        t = np.asarray(times, dtype=np.int64)
        if relative and self.start_ns is not None:
            t = t - self.start_ns
        return t.astype(np.float64) * 1e-9, np.asarray(values)

    # ------------------------------------------------------------------ helpers
    def _check_topics(self, topics: Iterable[str] | str | None) -> set[str] | None:
        if topics is None:
            return None
        wanted = {topics} if isinstance(topics, str) else set(topics)
        missing = sorted(wanted - set(self._topics))
        if missing:
            present = ", ".join(sorted(self._topics)) or "none"
            raise BagError(
                f"topic(s) {', '.join(missing)} not in bag {self.path}; topics present: {present}"
            )
        return wanted

    def _decode(self, path: Path, topic: str, msgtype: str, log_time: int, data: bytes) -> Any:
        if self._typestore is None:
            self._typestore = _build_typestore(self._scans)
        if len(data) < 4 or data[0] != 0 or data[1] > 1:
            raise BagError(
                f"{path}: message on {topic} at {log_time} ns is not CDR "
                f"(encapsulation header {bytes(data[:4]).hex()})"
            )
        try:
            msgdef = self._typestore.get_msgdef(msgtype)
            func = msgdef.deserialize_cdr_le if data[1] else msgdef.deserialize_cdr_be
            decoded, _end = func(memoryview(data)[4:], 0, msgdef.cls, self._typestore)
        except KeyError:
            raise BagError(f"{path}: no definition of {msgtype} for topic {topic}") from None
        except _DECODE_ERRORS as err:
            raise BagError(
                f"{path}: cannot decode {msgtype} on {topic} at {log_time} ns: {err}"
            ) from err
        return decoded


# ---------------------------------------------------------------------- file discovery
def _resolve_files(path: Path) -> list[Path]:
    if not path.exists():
        raise BagError(f"{path}: no such bag directory or file")
    if path.is_file():
        return [path]
    meta_path = path / "metadata.yaml"
    if meta_path.is_file():
        return _files_from_metadata(meta_path)
    files = sorted(path.glob("*.mcap"), key=_split_index)
    if not files:
        raise BagError(f"{path}: not a bag directory (no metadata.yaml and no .mcap file)")
    return files


def _files_from_metadata(meta_path: Path) -> list[Path]:
    try:
        doc = yaml.safe_load(meta_path.read_text(encoding="utf-8"))
        info = doc["rosbag2_bagfile_information"]
        storage = info["storage_identifier"]
        names = list(info["relative_file_paths"])
        compression = info.get("compression_mode") or ""
    except (OSError, UnicodeDecodeError, yaml.YAMLError, TypeError, KeyError) as err:
        raise BagError(f"{meta_path}: not a rosbag2 metadata file ({err!r})") from None
    if storage != "mcap":
        raise BagError(f"{meta_path}: storage {storage!r} is not supported (only 'mcap')")
    if compression:
        raise BagError(
            f"{meta_path}: rosbag2 {compression!r} compression is not supported "
            "(MCAP chunk compression is)"
        )
    files = [meta_path.parent / PurePath(name).name for name in names]
    missing = [str(p) for p in files if not p.is_file()]
    if missing:
        raise BagError(f"{meta_path}: listed bag files are missing: {', '.join(missing)}")
    if not files:
        raise BagError(f"{meta_path}: lists no bag files")
    return files


def _split_index(path: Path) -> tuple[int, str]:
    match = re.search(r"_(\d+)\.mcap$", path.name)
    return (int(match.group(1)) if match else -1, path.name)


# ---------------------------------------------------------------------- scanning a file
def _scan_file(path: Path) -> _FileScan:
    try:
        size = path.stat().st_size
        f = path.open("rb")
    except OSError as err:
        raise BagError(f"{path}: cannot open: {err.strerror}") from None
    with f:
        if size == 0:
            raise BagError(f"{path}: empty file (0 bytes), not an MCAP bag")
        head = f.read(len(MAGIC))
        if head != MAGIC:
            if len(head) < len(MAGIC) and MAGIC.startswith(head):
                raise BagError(f"{path}: truncated to {size} bytes, inside the MCAP magic")
            raise BagError(f"{path}: not an MCAP file (starts with {head!r}, expected {MAGIC!r})")
        scan = None
        if _has_footer(f, size):
            note = ""
            try:
                scan = _scan_indexed(f, path, size)
            except BagError:
                raise
            except (*_PARSE_ERRORS, OSError) as err:  # OSError: seek to a damaged offset
                note = f"summary unreadable ({type(err).__name__}: {err}); "
        else:
            note = "no footer (writer killed?); "
        if scan is None:
            scan = _scan_sequential(f, path, size, note)
    _validate(scan)
    return scan


def _has_footer(f: IO[bytes], size: int) -> bool:
    """True if the file ends with a well-formed footer whose offsets lie inside the file."""
    if size < 2 * len(MAGIC) + _FOOTER_RECORD:
        return False
    footer_start = size - _FOOTER_RECORD - len(MAGIC)
    f.seek(footer_start)
    tail = f.read(_FOOTER_RECORD + len(MAGIC))
    opcode_and_length = b"\x02" + (20).to_bytes(8, "little")
    if not (tail.endswith(MAGIC) and tail.startswith(opcode_and_length)):
        return False
    summary_start, offsets_start = struct.unpack_from("<QQ", tail, 9)
    return summary_start < footer_start and offsets_start < footer_start


def _scan_indexed(f: IO[bytes], path: Path, size: int) -> _FileScan | None:
    """Read the summary; None if there is none to use.  Damage raises ``_PARSE_ERRORS``."""
    _check_summary_crc(f, size)
    f.seek(0)
    reader = SeekingReader(f, validate_crcs=True)
    header = reader.get_header()
    summary = reader.get_summary()
    if summary is None or summary.statistics is None:
        return None
    if summary.statistics.message_count and not summary.chunk_indexes:
        return None  # unchunked file: messages are found by reading it through
    data_end = size - _FOOTER_RECORD - len(MAGIC)
    for index in summary.chunk_indexes:
        if index.chunk_start_offset + index.chunk_length > data_end:
            raise ValueError(f"chunk index points past the data ({index.chunk_start_offset})")
    for index in summary.metadata_indexes:
        if index.offset + index.length > data_end:
            raise ValueError(f"metadata index points past the data ({index.offset})")
    stats = summary.statistics
    scan = _FileScan(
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
    footer_start = size - _FOOTER_RECORD - len(MAGIC)
    f.seek(footer_start)
    footer = f.read(_FOOTER_RECORD)
    summary_start, _offsets, crc = struct.unpack_from("<QQI", footer, 9)
    if crc == 0:
        return
    start = summary_start or footer_start
    f.seek(start)
    computed = zlib.crc32(footer[:-4], zlib.crc32(f.read(footer_start - start)))
    if computed != crc:
        raise ValueError("summary CRC mismatch")


def _scan_sequential(f: IO[bytes], path: Path, size: int, note: str) -> _FileScan:
    scan = _FileScan(path=path, indexed=False)
    f.seek(0)
    good_end = 0
    chunks = 0
    try:
        for is_chunk, unit in _units(f, size):
            if scan.units == 0 and not (len(unit) == 1 and isinstance(unit[0], Header)):
                raise BagError(f"{path}: the first MCAP record is not a header")
            for record in unit:
                _account(scan, record)
            scan.units += 1
            chunks += is_chunk
            good_end = f.tell()
    except BagError:
        raise
    except _PARSE_ERRORS as err:
        reason = f"{type(err).__name__}: {err}" if str(err) else type(err).__name__
        if scan.units == 0:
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


def _data_records(f: IO[bytes], size: int) -> Iterator[Any]:
    """The data section's records in file order, chunks not opened.  Ends at the data end
    record (the summary after it only repeats what came before) or the footer; damage
    raises one of ``_PARSE_ERRORS``."""
    for record in StreamReader(f, emit_chunks=True, record_size_limit=size).records:
        if isinstance(record, DataEnd | Footer):
            return
        yield record


def _units(f: IO[bytes], size: int) -> Iterator[tuple[bool, list[Any]]]:
    """:func:`_data_records` as ``(is_chunk, records)``: a chunk's content as one list,
    any other record as a one-element list."""
    for record in _data_records(f, size):
        if isinstance(record, Chunk):
            yield True, _open_chunk(record)
        else:
            yield False, [record]


def _open_chunk(chunk: Chunk) -> list[Any]:
    plain = replace(chunk, compression="", data=_decompress(chunk), uncompressed_crc=0)
    return breakup_chunk(plain, validate_crc=False)


def _decompress(chunk: Chunk) -> bytes:
    """The chunk's records, checked against its size and CRC (when it has one)."""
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


def _account(scan: _FileScan, record: Any) -> None:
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


def _validate(scan: _FileScan) -> None:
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


# ---------------------------------------------------------------------- reading messages
# A message as the readers below yield it: (channel, log_time, publish_time, CDR bytes).
_Item = tuple[Channel, int, int, bytes]


def _channel_filter(scan: _FileScan, topics: set[str] | None) -> set[int]:
    return {cid for cid, ch in scan.channels.items() if topics is None or ch.topic in topics}


def _indexed_messages(
    scan: _FileScan, topics: set[str] | None, start_ns: int | None, end_ns: int | None
) -> Iterator[_Item]:
    """Messages of a file with a summary, in log-time order, one chunk in memory at a time
    (chunks whose time ranges overlap are merged)."""
    keep = _channel_filter(scan, topics)
    lo = -1 if start_ns is None else start_ns
    hi = 2**64 if end_ns is None else end_ns
    chunks = [
        c
        for c in scan.chunk_indexes
        if c.message_end_time >= lo
        and c.message_start_time < hi
        and (not c.message_index_offsets or keep.intersection(c.message_index_offsets))
    ]
    chunks.sort(key=lambda c: (c.message_start_time, c.chunk_start_offset))
    with scan.path.open("rb") as f:
        try:
            for group in _overlapping(chunks):
                parts = [_indexed_chunk(f, scan, c, keep, lo, hi) for c in group]
                if len(parts) == 1:
                    yield from parts[0]
                else:
                    yield from heapq.merge(*parts, key=itemgetter(1))
        except (*_PARSE_ERRORS, OSError) as err:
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
    f: IO[bytes], scan: _FileScan, index: ChunkIndex, keep: set[int], lo: int, hi: int
) -> Iterator[_Item]:
    """The wanted messages of one chunk in log-time order.

    The order comes from the chunk's message indexes (vectorized), so the messages are
    cut out one at a time as they are yielded; without usable indexes every record header
    is parsed first.  All file reads happen before the first message is yielded.
    """
    f.seek(index.chunk_start_offset + 1 + 8)
    data = _decompress(Chunk.read(ReadDataStream(f)))
    order = _index_order(f, index, keep, lo, hi, len(data))
    if order is None:
        yield from _chunk_messages(data, scan.channels, keep, lo, hi)
        return
    channels = scan.channels
    unpack = struct.unpack_from
    for offset in order:
        (length,) = unpack("<Q", data, offset + 1)
        cid, _seq, log_time, publish_time = unpack("<HIQQ", data, offset + 9)
        end = offset + 9 + length
        if data[offset] != 0x05 or cid not in keep or end > len(data):
            raise ValueError(f"message index points at a bad record (offset {offset})")
        yield channels[cid], log_time, publish_time, data[offset + 31 : end]


def _index_order(
    f: IO[bytes], index: ChunkIndex, keep: set[int], lo: int, hi: int, data_size: int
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
        if cid not in keep:
            continue
        rel = position - base
        if rel < 0 or rel + 15 > len(block) or block[rel] != 0x07:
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


def _chunk_messages(
    data: bytes, channels: dict[int, Channel], keep: set[int], lo: int, hi: int
) -> Iterator[_Item]:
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
        if opcode == 0x05:  # Message
            cid, _seq, log_time, publish_time = unpack("<HIQQ", data, body)
            if cid in keep and lo <= log_time < hi:
                spans.append((log_time, publish_time, cid, body + 22, pos))
    times = [span[0] for span in spans]
    if times != sorted(times):
        spans.sort(key=itemgetter(0))
    for log_time, publish_time, cid, start, end in spans:
        yield channels[cid], log_time, publish_time, data[start:end]


def _sequential_messages(
    scan: _FileScan, topics: set[str] | None, start_ns: int | None, end_ns: int | None
) -> Iterator[_Item]:
    """Messages of a file read without its summary, up to the extent found when it was
    opened: file order, each chunk sorted by log time."""
    keep = _channel_filter(scan, topics)
    lo = -1 if start_ns is None else start_ns
    hi = 2**64 if end_ns is None else end_ns
    with scan.path.open("rb") as f:
        records = _data_records(f, os.fstat(f.fileno()).st_size)
        for _ in range(scan.units):
            try:
                record = next(records)
                if isinstance(record, Chunk):
                    yield from _chunk_messages(_decompress(record), scan.channels, keep, lo, hi)
                elif (
                    isinstance(record, Message)
                    and record.channel_id in keep
                    and lo <= record.log_time < hi
                ):
                    channel = scan.channels[record.channel_id]
                    yield channel, record.log_time, record.publish_time, record.data
            except (StopIteration, *_PARSE_ERRORS) as err:
                raise BagError(f"{scan.path}: changed since it was opened ({err!r})") from None


# ---------------------------------------------------------------------- decoding
def _build_typestore(scans: list[_FileScan]) -> Any:
    """A typestore holding the definitions the bag's own schemas carry.

    Schemas without a definition text fall back to ROS 2 Jazzy's definitions.
    """
    schemas: dict[str, tuple[Path, Schema]] = {}
    for scan in scans:
        for schema in scan.schemas.values():
            schemas.setdefault(schema.name, (scan.path, schema))
    typs: dict[str, Any] = {}
    fallback: list[str] = []
    for name, (path, schema) in schemas.items():
        try:
            text = schema.data.decode("utf-8")
            if not text.strip():
                fallback.append(name)
            elif schema.encoding == "ros2idl":
                typs.update(_types_from_idl(text))
            else:
                typs.update(get_types_from_msg(text, name))
        except (UnicodeDecodeError, TypesysError) as err:
            raise BagError(f"{path}: cannot parse the definition of {name}: {err}") from err
    store = get_typestore(Stores.EMPTY)
    if fallback:
        typs = {**_closure(get_typestore(Stores.ROS2_JAZZY), fallback), **typs}
    try:
        store.register(typs)
    except TypesysError as err:
        files = ", ".join(str(scan.path) for scan in scans)
        raise BagError(f"{files}: inconsistent message definitions: {err}") from err
    return store


def _types_from_idl(text: str) -> dict[str, Any]:
    typs: dict[str, Any] = {}
    if text.startswith(_SECTION + "IDL: "):
        for section in text.split(_SECTION)[1:]:
            _hdr, idl = section.split("\n", 1)
            typs.update(get_types_from_idl(idl))
    else:
        typs.update(get_types_from_idl(text))
    return typs


def _closure(store: Any, names: list[str]) -> dict[str, Any]:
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
