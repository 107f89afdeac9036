"""The command line of a node process, checked before rclpy sees it (one-line errors).

rclpy raises an ``RCLError`` traceback (exit code 1) for a ``--params-file`` that does
not exist and for a remap rule whose name is not a valid ROS name, and starts the node
for ``--help``.  :func:`check_ros_args` refuses such a command line with the package's
one-line error (:class:`~hyst_vsc_ros.experiment.ConfigError`, exit code 2 from
:func:`~hyst_vsc_ros.nodes.spin.run_node`) before anything starts; :func:`wants_help`
tells a node to print its usage instead of starting.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ..experiment import ConfigError

__all__ = ["MAX_PARAMS_FILE_BYTES", "check_ros_args", "ros_arg_values", "usage",
           "wants_help"]

#: A parameter file larger than this is refused (the shipped ones are ~4 kB).
MAX_PARAMS_FILE_BYTES = 1 << 20
_HELP = ("-h", "--help")


def ros_arg_values(argv: Sequence[str], flags: Sequence[str]) -> list[str]:
    """The values following any of ``flags`` inside ``--ros-args`` ... [``--``]."""
    inside, out = False, []
    for i, arg in enumerate(argv):
        if arg == "--ros-args":
            inside = True
        elif arg == "--":
            inside = False
        elif inside and arg in flags and i + 1 < len(argv):
            out.append(argv[i + 1])
    return out


def _non_ros(argv: Sequence[str]) -> list[str]:
    inside, out = False, []
    for arg in argv:
        if arg == "--ros-args":
            inside = True
        elif arg == "--":
            inside = False
        elif not inside:
            out.append(arg)
    return out


def wants_help(argv: Sequence[str]) -> bool:
    """``-h`` / ``--help`` outside ``--ros-args``."""
    return any(a in _HELP for a in _non_ros(argv[1:]))


def usage(name: str, doc: str) -> str:
    """What a node's ``--help`` prints."""
    return (f"usage: ros2 run hyst_vsc_ros {name} [--ros-args [--params-file FILE] "
            f"[-p NAME:=VALUE] [-r FROM:=TO] ...]\n\n{doc.strip()}\n\nParameters: "
            "docs/ros-guide.md, or `ros2 param describe` on the running node.")


def _check_params_file(text: str) -> None:
    path = Path(text)
    try:
        size = path.stat().st_size
    except OSError as err:
        raise ConfigError(f"--params-file {text}: {err.strerror or err}") from None
    if not path.is_file():
        raise ConfigError(f"--params-file {text}: not a file")
    if size > MAX_PARAMS_FILE_BYTES:
        raise ConfigError(f"--params-file {text}: {size} bytes, more than the "
                          f"{MAX_PARAMS_FILE_BYTES} a parameter file may have")
    try:
        with open(path, "rb"):
            pass
    except OSError as err:
        raise ConfigError(f"--params-file {text}: {err.strerror or err}") from None


def _check_remap(rule: str) -> None:
    from rclpy.exceptions import (
        InvalidNamespaceException,
        InvalidNodeNameException,
        InvalidTopicNameException,
    )
    from rclpy.validate_namespace import validate_namespace
    from rclpy.validate_node_name import validate_node_name
    from rclpy.validate_topic_name import validate_topic_name

    lhs, sep, rhs = rule.partition(":=")
    if not sep:
        raise ConfigError(f"-r {rule}: a remap rule is FROM:=TO")
    lhs = lhs.rsplit(":", 1)[-1] if lhs.count(":") == 1 and not lhs.startswith(
        ("/", "~")) else lhs  # node:from:=to
    try:
        if lhs == "__node" or lhs == "__name":
            validate_node_name(rhs)
        elif lhs == "__ns":
            validate_namespace(rhs)
        else:
            validate_topic_name(lhs)
            validate_topic_name(rhs)
    except (InvalidNodeNameException, InvalidNamespaceException,
            InvalidTopicNameException) as err:
        first = str(err).splitlines()[0].strip()
        raise ConfigError(f"-r {rule}: not a valid ROS name ({first})") from None


def check_ros_args(argv: Sequence[str]) -> None:
    """Every ``--params-file`` is a readable file of sane size, every ``-r`` rule names
    valid ROS names; a ``-p`` rule is checked by
    :func:`~hyst_vsc_ros.nodes.parameters.check_param_rules`.

    Raises
    ------
    ConfigError
        One line naming the argument and the rule it breaks.
    """
    for path in ros_arg_values(argv, ("--params-file",)):
        _check_params_file(path)
    for rule in ros_arg_values(argv, ("-r", "--remap")):
        _check_remap(rule)
