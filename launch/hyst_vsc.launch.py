"""Launch plant, actuator and controller (and optionally the recorder) of hyst_vsc_ros.

    ros2 launch hyst_vsc_ros hyst_vsc.launch.py
    ros2 launch hyst_vsc_ros hyst_vsc.launch.py params_file:=/path/to/my.yaml
    ros2 launch hyst_vsc_ros hyst_vsc.launch.py record:=true bag:=/tmp/run1
    ros2 launch hyst_vsc_ros hyst_vsc.launch.py namespace:=robot1 executor:=single
    ros2 launch hyst_vsc_ros hyst_vsc.launch.py single_process:=true [record:=true]

Every node reads the same parameter file (its own section plus ``/**``); with the
shipped files they run in sim mode (lockstep on the plant's ``/clock``, every node
``use_sim_time``).  The nodes shake hands before the first state, so the start order
does not matter; ``record:=true`` also gives every node ``wait_for_recorder: true``, so
the recording begins at x0, exactly as ``hyst-vsc bringup --record`` (docs/clock-modes.md).
``single_process:=true`` starts the ``sim_container`` executable instead: the same
nodes, parameters and remaps in one process and one executor (with ``record:=true``
the recorder too, writing to ``bag``), as ``hyst-vsc bringup --single-process``; it is
started without a node name (a name would rename every node in it).
Set
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a ROS_DOMAIN_ID of your own in the shell
that launches it to keep the run on this machine.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import AndSubstitution, LaunchConfiguration, NotSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

from hyst_vsc_ros.topics import NODES
from launch import LaunchDescription

PACKAGE = "hyst_vsc_ros"
#: The executable of single_process:=true (hyst_vsc_ros.nodes.sim_container).
CONTAINER = "sim_container"


def generate_launch_description() -> LaunchDescription:
    default_params = os.path.join(get_package_share_directory(PACKAGE), "config", "fig3.yaml")
    params_file = LaunchConfiguration("params_file")
    namespace = LaunchConfiguration("namespace")
    record = LaunchConfiguration("record")
    single = LaunchConfiguration("single_process")
    actions = [
        DeclareLaunchArgument("params_file", default_value=default_params,
                              description="ROS 2 parameter file for all nodes"),
        DeclareLaunchArgument("namespace", default_value="",
                              description="namespace of every node and topic"),
        DeclareLaunchArgument("record", default_value="false",
                              description="also start the recorder (MCAP bag)"),
        DeclareLaunchArgument("bag", default_value="hyst_vsc_bag",
                              description="output directory of the recorder"),
        DeclareLaunchArgument("executor", default_value="events",
                              description="rclpy executor of the nodes: events or single"),
        DeclareLaunchArgument("single_process", default_value="false",
                              description="the nodes (and the recorder) in one process: "
                                          "the sim_container executable"),
        SetEnvironmentVariable("HYST_VSC_EXECUTOR", LaunchConfiguration("executor")),
        # the recorder first, so that it is subscribed when the loop closes
        Node(package=PACKAGE, executable="recorder", name="recorder", namespace=namespace,
             arguments=[LaunchConfiguration("bag")], output="screen",
             condition=IfCondition(AndSubstitution(record, NotSubstitution(single)))),
    ]
    # the same gate as bringup --record: a parameter, read by every node at start-up
    gate = {"wait_for_recorder": ParameterValue(record, value_type=bool)}
    for name in NODES:
        actions.append(Node(package=PACKAGE, executable=name, name=name, namespace=namespace,
                            parameters=[params_file, gate], output="screen",
                            sigterm_timeout="5", emulate_tty=True,
                            condition=UnlessCondition(single)))
    # one process: no name (it would rename every node in it); the recorder inside it
    for recorded in (True, False):
        actions.append(Node(
            package=PACKAGE, executable=CONTAINER, namespace=namespace,
            arguments=["--record", LaunchConfiguration("bag")] if recorded else [],
            parameters=[params_file, gate], output="screen", sigterm_timeout="5",
            emulate_tty=True, condition=IfCondition(AndSubstitution(
                single, record if recorded else NotSubstitution(record)))))
    return LaunchDescription(actions)
