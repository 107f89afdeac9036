"""Test environment shared by every test file (loaded by pytest before any test module).

Network rule: every rclpy process of a test run -- this one and every subprocess, which
inherit the environment -- keeps DDS discovery on this machine
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) and uses the run's ``ROS_DOMAIN_ID``: the
outer environment's if it sets one, else one derived from the pytest pid, so that
parallel runs do not see each other.  Plots render off-screen.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

_DOMAIN = os.environ.get("ROS_DOMAIN_ID", "").strip()
DOMAIN_ID = int(_DOMAIN) if _DOMAIN.isdigit() else os.getpid() % 90 + 5
os.environ["ROS_DOMAIN_ID"] = str(DOMAIN_ID)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("MPLBACKEND", "Agg")

# test helpers (ros_helpers, reference) import as top-level modules
sys.path.insert(0, str(Path(__file__).resolve().parent))
