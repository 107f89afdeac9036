"""Read ROS 2 MCAP bags without ROS, including files left behind by a killed writer.

:func:`open_bag` takes a bag directory (rosbag2 layout, with or without ``metadata.yaml``)
or a single ``.mcap`` file.  A complete file is read through its summary and indexes
(:mod:`.index`); a file without a usable summary (the writer was killed, so there is no
footer) is read record by record (:mod:`.recovery`), keeping every chunk that is
complete and intact and stopping cleanly at the first one that is not.  Such a reader says
``recovered == True`` and explains where it stopped in :attr:`BagReader.notes`.

Messages are decoded with rosbags' CDR deserializer, using the message definitions stored
in the file itself (:mod:`.cdr`), so bags of custom types read without their packages
installed.

Anything that is not a readable ROS 2 bag raises :class:`BagError` (a ``ValueError``) with a
message naming the file and the problem.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Iterable, Iterator
from operator import attrgetter
from pathlib import Path, PurePath
from typing import Any, NamedTuple

import numpy as np
import yaml

from .cdr import build_typestore, decode_cdr
from .errors import PARSE_ERRORS, BagError
from .index import has_footer, indexed_messages, scan_indexed
from .mcap_file import MAGIC, FileScan, validate_scan
from .qos import QosProfile, qos_profiles_from_yaml
from .recovery import scan_sequential, sequential_messages
from .yaml_load import load_bounded

__all__ = ["BagError", "BagMessage", "BagReader", "TopicInfo", "open_bag"]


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
                source = indexed_messages(scan, wanted, start_ns, end_ns)
            else:
                source = sequential_messages(scan, wanted, start_ns, end_ns)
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
            self._typestore = build_typestore(
                (scan.path, schema) for scan in self._scans for schema in scan.schemas.values()
            )
        return decode_cdr(
            self._typestore, msgtype, data, path=path, topic=topic, log_time_ns=log_time
        )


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
        raise BagError(f"{path}: not a bag directory (no metadata.yaml and no .mcap file)"
                       + _bag_hint(path))
    return files


def _bag_hint(path: Path) -> str:
    """'; did you mean DIR/log?' when a subdirectory of ``path`` is a bag (a run
    directory of ``hyst-vsc simulate`` or ``bringup --record``), else ''."""
    try:
        subdirs = sorted(p for p in path.iterdir() if p.is_dir())
    except OSError:
        return ""
    bags = [p for p in subdirs if (p / "metadata.yaml").is_file() or any(p.glob("*.mcap"))]
    bags.sort(key=lambda p: p.name != "log")  # the run layout's own name first
    return f"; did you mean {bags[0]}?" if bags else ""


#: Largest ``metadata.yaml`` read (rosbag2 writes a few kilobytes per file and topic).
MAX_METADATA_BYTES = 16 << 20


def _files_from_metadata(meta_path: Path) -> list[Path]:
    try:
        size = meta_path.stat().st_size
        if size > MAX_METADATA_BYTES:
            raise BagError(f"{meta_path}: {size:,} bytes, not a rosbag2 metadata file (at "
                           f"most {MAX_METADATA_BYTES:,})")
        doc = load_bounded(meta_path.read_text(encoding="utf-8"), str(meta_path))
        info = doc["rosbag2_bagfile_information"]
        storage = info["storage_identifier"]
        names = list(info["relative_file_paths"])
        compression = info.get("compression_mode") or ""
    except BagError:
        raise
    except (OSError, UnicodeDecodeError, yaml.YAMLError, TypeError, KeyError) as err:
        raise BagError(f"{meta_path}: not a rosbag2 metadata file ({err!r})") from None
    except ValueError as err:  # a bound of load_bounded: an alias bomb, a duplicate key
        raise BagError(f"not a rosbag2 metadata file: {err}") from None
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


# ---------------------------------------------------------------------- opening a file
def _scan_file(path: Path) -> FileScan:
    """What the MCAP file at ``path`` holds: through its summary when it is usable,
    record by record otherwise; checked to be a ROS 2 bag."""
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
        if has_footer(f, size):
            note = ""
            try:
                scan = scan_indexed(f, path, size)
            except BagError:
                raise
            except (*PARSE_ERRORS, OSError) as err:  # OSError: seek to a damaged offset
                note = f"summary unreadable ({type(err).__name__}: {err}); "
        else:
            note = "no footer (writer killed?); "
        if scan is None:
            scan = scan_sequential(f, path, size, note)
    validate_scan(scan)
    return scan
