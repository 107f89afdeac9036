"""ament_python package setup for hyst_vsc_ros (works with colcon and with pip)."""

from glob import glob

from setuptools import find_packages, setup

package_name = "hyst_vsc_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "bench", "bench.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    extras_require={
        # compiled working-point bank for the batch simulator (same numbers, faster)
        "fast": ["numba>=0.59"],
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
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "plant = hyst_vsc_ros.nodes.plant_node:main",
            "actuator = hyst_vsc_ros.nodes.actuator_node:main",
            "controller = hyst_vsc_ros.nodes.controller_node:main",
            "recorder = hyst_vsc_ros.nodes.recorder_node:main",
            "player = hyst_vsc_ros.commands.play:main",
            "exciter = hyst_vsc_ros.nodes.exciter_node:main",
            "hyst-vsc = hyst_vsc_ros.cli:main",
        ],
    },
)
