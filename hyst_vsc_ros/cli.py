"""``hyst-vsc``: the project command.

Subcommands (each is also ``python -m <module>`` on its own)::

    hyst-vsc bringup PARAMS.yaml [--duration S] [--record DIR]   three ROS 2 nodes (+ recorder)
    hyst-vsc simulate PARAMS.yaml [--out DIR]                    the same run offline
    hyst-vsc sweep PARAMS.yaml [-n 1000]                         Monte Carlo over the boxes
    hyst-vsc report LOG [--compare LOG2]                         metrics, plots, JSON of a log
    hyst-vsc play LOG [--rate R] [--loop] ...                    republish a log (ros2 bag play)
    hyst-vsc resim LOG ...                                       re-simulate a log's inputs
    hyst-vsc record DIR                                          record the topics of a run
    hyst-vsc plot-loop [--preset ...] --out PNG                  the hysteresis characteristic
    hyst-vsc figures PARAMS.yaml --out PNG                       the paper's four panels
    hyst-vsc certify PARAMS.yaml [-n 20]                         robustness over the whole box
    hyst-vsc design-map PARAMS.yaml                              metrics over (lambda, epsilon)
    hyst-vsc excite PARAMS.yaml --out DIR                        an input that visits every line
    hyst-vsc identify LOG|CSV --out DIR [--noise D]              hysteresis and box from data
    hyst-vsc identify-plant LOG|CSV --base P --out DIR           plant parameters and box

Any subcommand takes ``-h``; ``hyst-vsc --version`` prints the version.  Exit codes: 0
done, 2 bad input (one line on stderr, nothing written; also no command at all), 130
interrupted (Ctrl-C: one line, no traceback; what was cut short is not left looking
complete), others as each command documents (e.g. 1: ``report`` could not pair u,
``sweep`` had failed runs).
"""

from __future__ import annotations

import difflib
import importlib
import sys

from . import __version__
from .progress import end_open_line, stdout_gone

__all__ = ["main", "COMMANDS"]

#: subcommand → (module with ``main(argv) -> int``, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "bringup": ("hyst_vsc_ros.commands.bringup",
                "start plant, actuator, controller (and recorder)"),
    "simulate": ("hyst_vsc_ros.commands.simulate", "run a parameter file offline"),
    "sweep": ("hyst_vsc_ros.commands.sweep", "Monte Carlo over the uncertainty boxes"),
    "figures": ("hyst_vsc_ros.commands.figures", "render the paper's Fig. 3 / Fig. 4 panels"),
    "plot-loop": ("hyst_vsc_ros.commands.plot_loop", "draw the hysteresis characteristic"),
    "record": ("hyst_vsc_ros.nodes.recorder_node", "record a run's topics to MCAP"),
    "play": ("hyst_vsc_ros.commands.play", "republish a log with its timing"),
    "resim": ("hyst_vsc_ros.commands.resim", "feed a log into a fresh actuator/controller"),
    "report": ("hyst_vsc_ros.commands.report", "metrics, four-panel PNG and JSON of a log"),
    "certify": ("hyst_vsc_ros.commands.certify", "robustness certificate over the whole box"),
    "design-map": ("hyst_vsc_ros.commands.design_map", "metrics over a (lambda, epsilon) grid"),
    "excite": ("hyst_vsc_ros.commands.excite", "identification input and the actuator's answer"),
    "identify": ("hyst_vsc_ros.commands.identify", "hysteresis parameters and box from data"),
    "identify-plant": ("hyst_vsc_ros.commands.identify_plant",
                       "plant parameters and box from data"),
}


#: Modules that come from ROS 2 (or the extra "ros" of a pip install), not from PyPI.
_ROS_MODULES = frozenset({"rclpy", "rosgraph_msgs", "std_msgs", "sensor_msgs", "std_srvs",
                          "rcl_interfaces", "builtin_interfaces", "ament_index_python"})


def _usage() -> str:
    width = max(map(len, COMMANDS))
    lines = ["usage: hyst-vsc COMMAND [ARGS...]", "", "commands:"]
    lines += [f"  {name:<{width}}  {help_}" for name, (_, help_) in COMMANDS.items()]
    lines += ["", "hyst-vsc COMMAND -h shows the options of a command."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Dispatch to a subcommand's ``main``; returns its exit code.

    ``-h`` prints the commands (exit 0), ``--version`` the version; no command at all
    prints the commands on stderr with exit code 2, as a command line that is wrong.
    A reader of the output that leaves early (``hyst-vsc report LOG | head``) ends the
    command quietly with exit code 141, as SIGPIPE ends a shell tool, not a traceback;
    Ctrl-C ends it with one line and exit code 130 (128 + SIGINT, as a shell reports it).
    """
    try:
        return _dispatch(sys.argv[1:] if argv is None else list(argv))
    except BrokenPipeError:
        stdout_gone()
        return 141


def _dispatch(argv: list[str]) -> int:
    if not argv:
        print(_usage(), file=sys.stderr)
        return 2
    if argv[0] in ("-h", "--help", "help"):
        print(_usage())
        return 0
    if argv[0] in ("--version", "-V"):
        print(f"hyst-vsc {__version__}")
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        near = difflib.get_close_matches(name, COMMANDS, n=2, cutoff=0.6)
        hint = "; did you mean " + " or ".join(repr(m) for m in near) + "?" if near else ""
        print(f"hyst-vsc: error: unknown command {name!r}{hint} (hyst-vsc -h lists the "
              f"commands)", file=sys.stderr)
        return 2
    try:
        return int(importlib.import_module(COMMANDS[name][0]).main(rest) or 0)
    except KeyboardInterrupt:
        end_open_line()
        print(f"hyst-vsc {name}: interrupted (Ctrl-C) before it finished: no output of it "
              f"is complete", file=sys.stderr)
        return 130
    except ModuleNotFoundError as err:
        if (err.name or "").split(".")[0] not in _ROS_MODULES:
            raise
        print(f"hyst-vsc {name}: needs ROS 2 ({err.name} is not installed): source a ROS 2 "
              f"Jazzy install, or pip install 'hyst_vsc_ros[ros]' for its wheels",
              file=sys.stderr)
        return 2
    except SystemExit as done:  # argparse's -h and errors, in-process callers get the code
        code = done.code
        if code is None or isinstance(code, int):
            return int(code or 0)
        print(code, file=sys.stderr)
        return 1
    finally:  # its outputs are whole or given up: another command may write them
        from .io.claims import release_outputs

        release_outputs()


if __name__ == "__main__":
    sys.exit(main())
