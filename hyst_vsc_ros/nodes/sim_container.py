"""``sim_container``: plant, actuator and controller (and the recorder) in one process.

Usage::

    ros2 run hyst_vsc_ros sim_container [--record OUT_DIR [--overwrite]]
        --ros-args --params-file PARAMS [-p NAME:=VALUE] [-r __ns:=/robot1] ...

The nodes of a run as one process with one executor, as ROS 2 composition puts
components in one container: the same node classes, names, topics, QoS, parameters
and start handshake as ``ros2 run hyst_vsc_ros plant`` etc., so the run and its log are
the same; only the process boundaries go.  ``--ros-args`` apply to every node of the
process, so ``-r __node:=...`` would rename all of them: use a namespace or a
node-prefixed rule (``-r plant:joint_states:=/other``).  With ``--record OUT_DIR`` the
recorder (:mod:`.recorder_node`) joins the executor and every node gets
``wait_for_recorder: true``; at the end the loop's nodes leave the executor first, then
the recorder takes what is still queued and closes the bag.  Both clock modes (in wall
mode the three nodes' callbacks take turns in the one thread; periods a slow step
skipped are counted as missed).  Exit code as a node's (:func:`.spin.run_nodes`): 0, or
2 for a bad command line, parameter or output, or a node that stopped itself with 2.
The details: docs/ros-guide.md#one-process; the latency: docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from collections.abc import Iterator
from pathlib import Path

from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.utilities import remove_ros_args

from ..experiment import ConfigError
from ..io.bag.directory import check_replaceable
from .actuator_node import ActuatorNode
from .controller_node import ControllerNode
from .plant_node import PlantNode
from .ros_args import wants_help
from .spin import run_nodes

__all__ = ["NAME", "main"]

NAME = "sim_container"
#: Seconds the recorder may take to write what is queued once the loop's nodes are gone.
_DRAIN_S = 3.0
#: ... and it stops once nothing new came for this long.
_QUIET_S = 0.2


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=f"ros2 run hyst_vsc_ros {NAME}", add_help=False)
    ap.add_argument("--record", type=Path, default=None, metavar="OUT_DIR")
    ap.add_argument("--overwrite", action="store_true")
    return ap


def _options(argv: list[str]) -> argparse.Namespace:
    """The options before ``--ros-args`` (ConfigError: one line naming the problem)."""
    ns, stray = _parser().parse_known_args(remove_ros_args(argv)[1:])
    if stray:
        raise ConfigError(f"unexpected argument {stray[0]!r} (ROS arguments go after "
                          "--ros-args; --help for usage)")
    if ns.overwrite and ns.record is None:
        raise ConfigError("--overwrite needs --record OUT_DIR")
    if ns.record is not None:
        try:
            check_replaceable(ns.record.resolve(), overwrite=ns.overwrite)
        except FileExistsError as err:
            raise ConfigError(f"{err} (--overwrite replaces a bag directory)") from None
    return ns


def _nodes(record: Path | None, overwrite: bool) -> Iterator[Node]:
    """The run's nodes, the recorder first (the others wait for it)."""
    overrides = []
    if record is not None:
        from .recorder_node import RecorderNode, RecorderOptions

        yield RecorderNode(RecorderOptions(out=record, overwrite=overwrite))
        overrides = [Parameter("wait_for_recorder", Parameter.Type.BOOL, True)]
    yield PlantNode(parameter_overrides=overrides)
    yield ActuatorNode(parameter_overrides=overrides)
    yield ControllerNode(parameter_overrides=overrides)


def _finish(nodes: list[Node], executor: Executor) -> None:
    """The loop's nodes leave the executor (what it had already queued for them still
    runs, on live nodes: no new event reaches them); the recorder writes what is
    queued and closes the bag (a recorder that refused to start leaves nothing).  The
    nodes are destroyed after this, by :func:`.spin.run_nodes`."""
    from .recorder_node import RecorderNode

    recorders = [n for n in nodes if isinstance(n, RecorderNode)]
    for node in reversed(nodes):
        if node not in recorders:
            executor.remove_node(node)
            if isinstance(node, ControllerNode):
                node.publish_rows()  # a step's row still queued: the recorder takes it
    for rec in recorders:
        if rec.exit_code:
            rec.bag.close()
            shutil.rmtree(rec.bag.path, ignore_errors=True)
            continue
        # until nothing new for _QUIET_S (a spin may run a loop node's last callback)
        start = last = time.monotonic()
        count = rec.bag.message_count
        while time.monotonic() - start < _DRAIN_S and time.monotonic() - last < _QUIET_S:
            executor.spin_once(timeout_sec=0.02)
            if rec.bag.message_count != count:
                count, last = rec.bag.message_count, time.monotonic()
        rec.finish()
        print(rec.progress_line().replace("recorder:", "recorder: wrote", 1)
              + f" to {rec.bag.path}", file=sys.stderr, flush=True)


def main(args: list[str] | None = None) -> int:
    """``ros2 run hyst_vsc_ros sim_container [--record OUT_DIR] [--ros-args ...]``."""
    argv = list(sys.argv if args is None else args)
    ns = argparse.Namespace(record=None, overwrite=False)
    if not wants_help(argv):  # else run_nodes prints the usage
        try:
            ns = _options(argv)
        except ConfigError as err:
            print(f"{NAME}: error: {err}", file=sys.stderr)
            return 2
    return run_nodes(lambda: _nodes(ns.record, ns.overwrite), argv, NAME, __doc__ or "",
                     stray_ok=True, before_destroy=_finish, own_process=args is None)


if __name__ == "__main__":
    raise SystemExit(main())
