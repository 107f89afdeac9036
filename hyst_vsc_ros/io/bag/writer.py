"""Write ROS 2 bags (rosbag2 directory layout, MCAP storage) without ROS.

A bag is a directory ``<name>/`` holding ``<name>_0.mcap`` and ``metadata.yaml``, laid out
the way ``ros2 bag record -s mcap`` (rosbag2 Jazzy) lays them out, so ``ros2 bag info``,
``ros2 bag play``, Foxglove and the ``rosbags`` library open them: profile ``ros2``,
``ros2msg`` schemas with their dependencies in ``MSG:`` sections (as rosbag2's
``LocalMessageDefinitionSource``), ``cdr`` channels with ``offered_qos_profiles`` and
``topic_type_hash``, the ``rosbag2`` metadata record at open and at close, compressed
chunks with indexes, statistics and summary (docs/log-format.md, "Layout").

Chunks go to the operating system as soon as they are full (the file is unbuffered), so a
process killed with SIGKILL leaves a file that :mod:`.reader` recovers up
to its last complete chunk.  ``metadata.yaml`` is written by :meth:`BagWriter.close`.
Messages given as mappings are built by :func:`.cdr.build_message`.
"""

from __future__ import annotations

import os
import struct
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import mcap
from mcap.writer import CompressionType, Writer
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_typestore

from .cdr import build_message
from .directory import FileSink, prepare_directory
from .errors import BagError
from .qos import QosProfile, as_qos_profile, qos_profiles_to_yaml
from .yaml_dump import dump_yaml

#: rosbag2 bag metadata version written by ROS 2 Jazzy.
METADATA_VERSION = 9
#: MCAP's default chunk size, also rosbag2's default (768 KiB of uncompressed records).
DEFAULT_CHUNK_SIZE = 768 * 1024
#: Name of the MCAP metadata record holding the serialized bag metadata.
ROSBAG2_METADATA_NAME = "rosbag2"
ROS_DISTRO = "jazzy"
#: What the MCAP header names as the library that wrote the file, unless told.
LIBRARY = f"mcap-python {mcap.__version__}"

_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
    None: CompressionType.NONE,
}
_SERIALIZE_ERRORS = (TypeError, ValueError, OverflowError, AttributeError, struct.error, SerdeError)


class _Topic:
    """A declared topic: its type, offered QoS, MCAP channel, type hash and message count."""

    __slots__ = ("channel_id", "count", "msgtype", "name", "qos", "type_hash")

    def __init__(
        self, name: str, msgtype: str, qos: QosProfile, channel_id: int, type_hash: str
    ) -> None:
        self.name = name
        self.msgtype = msgtype
        self.qos = qos
        self.channel_id = channel_id
        self.type_hash = type_hash
        self.count = 0


class BagWriter:
    """Write a ROS 2 bag directory (MCAP storage) that rosbag2 Jazzy tools can open.

    Parameters
    ----------
    path : str or Path
        The bag directory to create; the MCAP file inside is ``<name>_0.mcap``.
    overwrite : bool
        Replace an existing bag directory at ``path``.  Only a directory holding nothing but
        ``*.mcap`` files and ``metadata.yaml`` is deleted; anything else is refused.
    chunk_size : int
        Uncompressed bytes of records per chunk.  Smaller chunks lose less data when the
        process is killed and compress less well.
    compression : {"zstd", "lz4", "none"}
        Chunk compression.
    typestore : rosbags Typestore, optional
        Message definitions; default is ROS 2 Jazzy's.  Pass a store with your own types
        registered to record custom messages.
    library : str, optional
        The MCAP header's ``library`` (who wrote the file); default :data:`LIBRARY`.

    Raises
    ------
    FileExistsError
        ``path`` exists and ``overwrite`` is false, or it is not a bag directory.
    BagError
        A parameter is invalid.

    Examples
    --------
    >>> with BagWriter("run1") as bag:                                   # doctest: +SKIP
    ...     bag.add_topic("/u", "std_msgs/msg/Float64")
    ...     bag.write_msg("/u", {"data": 0.5}, log_time_ns=1_000_000)
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        overwrite: bool = False,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        compression: str | None = "zstd",
        typestore: Any = None,
        library: str = LIBRARY,
    ) -> None:
        self._path = Path(path)
        if self._path.suffix == ".mcap":
            raise BagError(
                f"{self._path}: a bag is a directory; give the directory name without '.mcap' "
                f"(the file {self._path.stem}_0.mcap is created inside it)"
            )
        if compression not in _COMPRESSION:
            raise BagError(f"compression must be 'zstd', 'lz4' or 'none', got {compression!r}")
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size <= 0:
            raise BagError(f"chunk_size must be a positive int, got {chunk_size!r}")
        self._typestore = get_typestore(Stores.ROS2_JAZZY) if typestore is None else typestore
        prepare_directory(self._path, overwrite=overwrite)
        self._mcap_name = f"{self._path.name}_0.mcap"
        self._lock = threading.Lock()
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[str, int] = {}
        self._message_count = 0
        self._start_ns: int | None = None
        self._end_ns: int | None = None
        self._closed = False
        self._sink = FileSink(self.mcap_path)
        try:
            self._writer = Writer(
                self._sink,  # type: ignore[arg-type]
                chunk_size=chunk_size,
                compression=_COMPRESSION[compression],
            )
            self._writer.start(profile="ros2", library=library)
            self._writer.add_metadata(ROSBAG2_METADATA_NAME, self._rosbag2_record())
        except BaseException:
            self._sink.close()
            raise

    # ------------------------------------------------------------------ properties
    @property
    def path(self) -> Path:
        """The bag directory."""
        return self._path

    @property
    def mcap_path(self) -> Path:
        """The MCAP file inside the bag directory."""
        return self._path / self._mcap_name

    @property
    def closed(self) -> bool:
        """True once :meth:`close` has run."""
        return self._closed

    @property
    def message_count(self) -> int:
        """Messages written so far, all topics."""
        return self._message_count

    def topic_counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return {name: t.count for name, t in self._topics.items()}

    # ------------------------------------------------------------------ writing
    def add_topic(self, name: str, msgtype: str, qos: Any = None) -> None:
        """Declare a topic; must precede the first message on it.

        Parameters
        ----------
        name : str
            Absolute topic name, e.g. ``"/joint_states"``.
        msgtype : str
            ROS 2 type name, e.g. ``"sensor_msgs/msg/JointState"``; must be known to the
            typestore (its definition goes into the MCAP schema).
        qos : QosProfile, mapping, rclpy QoSProfile or None
            The QoS offered by the publisher (see :func:`~.qos.as_qos_profile`);
            default reliable, volatile, keep_last 10.

        Raises
        ------
        BagError
            The name is not absolute, the type is unknown, or the topic was already added
            with another type.
        """
        if not isinstance(name, str) or not name.startswith("/") or len(name) < 2:
            raise BagError(f"topic name must be absolute, like '/joint_states', got {name!r}")
        profile = as_qos_profile(qos)
        with self._lock:
            self._check_open()
            existing = self._topics.get(name)
            if existing is not None:
                if existing.msgtype != msgtype:
                    raise BagError(f"topic {name} was added as {existing.msgtype}, not {msgtype}")
                return
            if msgtype not in self._typestore.fielddefs:
                raise BagError(
                    f"unknown message type {msgtype!r} for topic {name}: not in the typestore "
                    "(ROS 2 Jazzy by default; pass typestore= with the type registered)"
                )
            schema_id = self._schemas.get(msgtype)
            if schema_id is None:
                text, _ = self._typestore.generate_msgdef(msgtype, ros_version=2)
                schema_id = self._writer.register_schema(
                    name=msgtype, encoding="ros2msg", data=text.encode()
                )
                self._schemas[msgtype] = schema_id
            type_hash = self._typestore.hash_rihs01(msgtype)
            channel_id = self._writer.register_channel(
                topic=name,
                message_encoding="cdr",
                schema_id=schema_id,
                metadata={
                    "offered_qos_profiles": qos_profiles_to_yaml([profile]),
                    "topic_type_hash": type_hash,
                },
            )
            self._topics[name] = _Topic(name, msgtype, profile, channel_id, type_hash)

    def write(self, topic: str, data: bytes | bytearray | memoryview, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Write one already CDR-serialized message (e.g. from a ``raw=True`` subscription).

        Parameters
        ----------
        topic : str
            A topic declared with :meth:`add_topic`.
        data : bytes-like
            The CDR bytes, including the 4-byte encapsulation header; stored verbatim.
        log_time_ns : int
            Receive time, nanoseconds (rosbag2's ``recv_timestamp``, MCAP ``log_time``).
        publish_time_ns : int, optional
            Send time, nanoseconds; defaults to ``log_time_ns``.
        """
        self._append(self._topic(topic), data, log_time_ns, publish_time_ns)

    def write_msg(self, topic: str, msg: Any, log_time_ns: int,
                  publish_time_ns: int | None = None) -> None:
        """Serialize a message to CDR (ROS-free, with rosbags) and write it.

        ``msg`` (a mapping or a rosbags message) holds the field values: nested messages
        may be mappings too, missing fields take their ROS defaults (0, ``""``, empty
        sequence), numeric arrays may be lists.  The other parameters are those of
        :meth:`write`.
        """
        entry = self._topic(topic)
        try:
            obj = build_message(self._typestore, entry.msgtype, msg)
            data = self._typestore.serialize_cdr(obj, entry.msgtype)
        except BagError:
            raise
        except _SERIALIZE_ERRORS as err:
            raise BagError(f"cannot serialize {entry.msgtype} for topic {topic}: {err}") from err
        self._append(entry, data, log_time_ns, publish_time_ns)

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write an MCAP metadata record (e.g. a run configuration as JSON strings).

        Parameters
        ----------
        name : str
            Record name, e.g. ``"hyst_vsc_ros.config"``; ``"rosbag2"`` is reserved.
        data : mapping of str to str
            The key/value pairs.
        """
        if not isinstance(name, str) or not name:
            raise BagError(f"metadata name must be a non-empty str, got {name!r}")
        if name == ROSBAG2_METADATA_NAME:
            raise BagError(f"metadata name {name!r} is reserved for the bag's own metadata")
        bad = [k for k, v in data.items() if not isinstance(k, str) or not isinstance(v, str)]
        if bad:
            raise BagError(
                f"metadata {name!r}: keys and values must be str (encode values as JSON); "
                f"offending keys: {bad!r}"
            )
        with self._lock:
            self._check_open()
            self._writer.add_metadata(name, dict(data))

    def flush(self) -> None:
        """End the current chunk now and hand it to the OS (costs compression ratio)."""
        with self._lock:
            self._check_open()
            self._writer.flush()

    def close(self) -> None:
        """Finish the MCAP file (``rosbag2`` record, summary, footer) and write
        ``metadata.yaml``.  Calling it again does nothing."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._writer.add_metadata(ROSBAG2_METADATA_NAME, self._rosbag2_record())
                self._writer.finish()
            finally:
                self._sink.close()
            text = "rosbag2_bagfile_information:\n" + dump_yaml(self.bag_metadata(), indent=2)
            tmp = self._path / "metadata.yaml.tmp"
            tmp.write_text(text, encoding="utf-8")
            os.replace(tmp, self._path / "metadata.yaml")

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ metadata
    def bag_metadata(self) -> dict[str, Any]:
        """The rosbag2 bag metadata (version 9) for what was written so far."""
        start = self._start_ns if self._start_ns is not None else 0
        duration = (self._end_ns - start) if self._end_ns is not None else 0
        return {
            "version": METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self._message_count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": t.name,
                        "type": t.msgtype,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": [t.qos.to_dict()],
                        "type_description_hash": t.type_hash,
                    },
                    "message_count": t.count,
                }
                for t in self._topics.values()
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self._mcap_name],
            "files": [
                {
                    "path": self._mcap_name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": self._message_count,
                }
            ],
            "custom_data": None,
            "ros_distro": ROS_DISTRO,
        }

    def _rosbag2_record(self) -> dict[str, str]:
        return {"serialized_metadata": dump_yaml(self.bag_metadata())}

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f"bag {self._path} is closed")

    def _topic(self, topic: str) -> _Topic:
        """The declared topic ``topic``; an error naming the topics added if there is none."""
        entry = self._topics.get(topic)
        if entry is None:
            present = ", ".join(sorted(self._topics)) or "none"
            raise BagError(
                f"topic {topic!r} was not added to bag {self._path} (call add_topic first); "
                f"topics added: {present}"
            )
        return entry

    def _append(
        self,
        entry: _Topic,
        data: bytes | bytearray | memoryview,
        log_time_ns: int,
        publish_time_ns: int | None,
    ) -> None:
        """Check one serialized message and hand it to the MCAP writer."""
        topic = entry.name
        if not isinstance(data, bytes | bytearray | memoryview):
            raise BagError(f"data for {topic} must be CDR bytes, got {type(data).__name__}")
        publish = log_time_ns if publish_time_ns is None else publish_time_ns
        if log_time_ns < 0 or publish < 0:
            raise BagError(f"timestamps must be >= 0 ns, got {log_time_ns} / {publish} on {topic}")
        with self._lock:
            self._check_open()
            self._writer.add_message(
                entry.channel_id, log_time_ns, data, publish, entry.count & 0xFFFFFFFF
            )
            entry.count += 1
            self._message_count += 1
            if self._start_ns is None or log_time_ns < self._start_ns:
                self._start_ns = log_time_ns
            if self._end_ns is None or log_time_ns > self._end_ns:
                self._end_ns = log_time_ns
