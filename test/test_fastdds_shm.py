"""Half-created Fast DDS shared-memory segments (hyst_vsc_ros.nodes.fastdds_shm).

Files are made in a temporary directory with the layout Fast DDS and Boost.Interprocess
give them (a 32-bit state word at offset 0, 2 = initialized); the state a killed
creator leaves (0 or 1, or a file of size 0) is found and removed only when no process
holds the file and it is old enough; a whole segment, a lock file, a young file and a
file this process holds open are left alone.
"""

import os
import struct
import sys
import time

import pytest

from hyst_vsc_ros.nodes.fastdds_shm import remove_stale_segments, stale_segments

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")

SIZE = 52_400


def segment(directory, name: str, state: int | None, age_s: float = 60.0):
    path = directory / name
    with path.open("wb") as f:
        if state is not None:
            f.write(struct.pack("=I", state) + bytes(SIZE - 4))
    old = time.time() - age_s
    os.utime(path, (old, old))
    return path


def test_half_created_segments_are_found_and_removed(tmp_path):
    stale = {segment(tmp_path, "fastrtps_port8163", 0),  # sized, never initialized
             segment(tmp_path, "fastrtps_port8165", 1),  # killed while initializing
             segment(tmp_path, "fastrtps_port8167", None),  # killed before sizing
             segment(tmp_path, "fastrtps_0123456789abcdef", 0)}
    whole = {segment(tmp_path, "fastrtps_port7000", 2),
             segment(tmp_path, "fastrtps_fedcba9876543210", 2)}
    others = {segment(tmp_path, "fastrtps_port7001_el", None),  # lock files are empty
              segment(tmp_path, "sem.fastrtps_port7001_mutex", 0),
              segment(tmp_path, "fastrtps_port9000", 0, age_s=0.0)}  # being created
    assert set(stale_segments(tmp_path)) == stale
    assert set(remove_stale_segments(tmp_path)) == stale
    assert {p for p in tmp_path.iterdir()} == whole | others
    assert stale_segments(tmp_path) == []


def test_a_segment_some_process_holds_open_is_not_stale(tmp_path):
    path = segment(tmp_path, "fastrtps_port8163", 0)
    with path.open("rb"):  # as its creator holds it while it builds the header
        assert stale_segments(tmp_path) == []
    assert stale_segments(tmp_path) == [path]


def test_a_missing_directory_has_none(tmp_path):
    assert stale_segments(tmp_path / "absent") == []
