"""ament_python package setup for hyst_vsc_ros (works with colcon and with pip)."""

from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

package_name = "hyst_vsc_ros"
HERE = Path(__file__).resolve().parent


def requirements(ros: bool) -> list[str]:
    """The runtime set of requirements.txt: the ROS 2 wheels (``ros``) or the rest.

    On a ROS 2 install rclpy and the messages come from ROS itself, so they are an extra
    (``pip install .[ros]`` in a plain virtualenv); the rest is required.
    """
    out = []
    for line in (HERE / "requirements.txt").read_text().splitlines():
        req = line.split("#", 1)[0].strip()
        if req and not req.startswith("-") and req.startswith("ros-") == ros:
            out.append(req)
    return out


setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "bench", "bench.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
        ("share/" + package_name + "/layouts", glob("layouts/*.json")),
    ],
    python_requires=">=3.11",
    install_requires=["setuptools", *requirements(ros=False)],
    extras_require={
        # the ROS 2 Jazzy wheels: nodes and bringup in a virtualenv without a ROS install
        "ros": requirements(ros=True),
        # hyst-vsc sweep --scheduler tcp://HOST:PORT
        "dask": ["dask[distributed]>=2024.1"],
        # bench/bench_batch.py compares against python-control
        "bench": ["control==0.10.*"],
    },
    zip_safe=True,
    maintainer="hyst_vsc_ros developers",
    maintainer_email="hyst-vsc-ros@example.com",
    description=(
        "Robust sliding-mode control of nonlinear plants with uncertain hysteresis "
        "actuators (Corradini, Orlando, Parlangeli) as ROS 2 nodes"
    ),
    long_description=(HERE / "README.md").read_text(encoding="utf-8"),
    long_description_content_type="text/markdown",
    license="Apache-2.0",
    classifiers=[
        "Programming Language :: Python :: 3",
        "Programming Language :: Python :: 3.11",
        "Programming Language :: Python :: 3.12",
        "Operating System :: POSIX :: Linux",
        "Topic :: Scientific/Engineering",
    ],
    entry_points={
        "console_scripts": [
            "plant = hyst_vsc_ros.nodes.plant_node:main",
            "actuator = hyst_vsc_ros.nodes.actuator_node:main",
            "controller = hyst_vsc_ros.nodes.controller_node:main",
            "sim_container = hyst_vsc_ros.nodes.sim_container:main",
            "recorder = hyst_vsc_ros.nodes.recorder_node:main",
            "player = hyst_vsc_ros.commands.play:main",
            "exciter = hyst_vsc_ros.nodes.exciter_node:main",
            "hyst-vsc = hyst_vsc_ros.cli:main",
        ],
    },
)
