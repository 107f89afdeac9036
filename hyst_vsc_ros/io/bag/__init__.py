"""ROS 2 bags without ROS: the rosbag2 directory layout with MCAP storage, CDR messages.

Nothing here knows this package's run logs (those are :mod:`hyst_vsc_ros.io.runlog`):
these modules read and write any ROS 2 Jazzy bag.

Modules
-------
writer      :class:`BagWriter`: a bag directory laid out as ``ros2 bag record -s mcap`` does
reader      :func:`open_bag` / :class:`BagReader`: complete files, split bags, and files
            cut short by a killed writer (``recovered``, ``notes``)
index       a complete MCAP file read through its summary and indexes
recovery    a file without a usable summary read record by record
mcap_file   what one MCAP file holds (``FileScan``) and how a chunk is read
cdr         message definitions, CDR decoding, messages built from mappings
qos         QoS profiles and rosbag2's YAML dialect for them
directory   the bag directory on disk, created or replaced safely
yaml_dump   rosbag2's YAML layout (``metadata.yaml``); yaml_load: YAML read within bounds
errors      :class:`BagError`, which every problem with a bag raises

The names most callers need are importable from here.
"""

from .errors import BagError
from .reader import BagReader, open_bag
from .writer import BagWriter

__all__ = ["BagError", "BagReader", "BagWriter", "open_bag"]
