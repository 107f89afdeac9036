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

Any subcommand takes ``-h``.  Exit codes: 0 done, 2 bad input (one line on stderr,
nothing written), others as each command documents (e.g. 1: ``report`` could not pair
u, ``sweep`` had failed runs).
"""

from __future__ import annotations

import importlib
import sys

__all__ = ["main", "COMMANDS"]

#: subcommand → (module with ``main(argv) -> int``, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "bringup": ("hyst_vsc_ros.commands.bringup",
                "start plant, actuator, controller (and recorder)"),
    "simulate": ("hyst_vsc_ros.commands.simulate", "run a parameter file offline"),
    "sweep": ("hyst_vsc_ros.commands.sweep", "Monte Carlo over the uncertainty boxes"),
    "figures": ("hyst_vsc_ros.commands.figures", "render the paper's Fig. 3 / Fig. 4 panels"),
    "plot-loop": ("hyst_vsc_ros.commands.plot_loop", "draw the hysteresis characteristic"),
    "record": ("hyst_vsc_ros.commands.record", "record a run's topics to MCAP"),
    "play": ("hyst_vsc_ros.commands.play", "republish a log with its timing"),
    "resim": ("hyst_vsc_ros.commands.resim", "feed a log into a fresh actuator/controller"),
    "report": ("hyst_vsc_ros.commands.report", "metrics, four-panel PNG and JSON of a log"),
    "certify": ("hyst_vsc_ros.commands.certify", "robustness certificate over the whole box"),
    "design-map": ("hyst_vsc_ros.commands.design_map", "metrics over a (lambda, epsilon) grid"),
    "excite": ("hyst_vsc_ros.commands.excite", "identification input and the actuator's answer"),
    "identify": ("hyst_vsc_ros.commands.identify", "hysteresis parameters and box from data"),
}


def _usage() -> str:
    width = max(map(len, COMMANDS))
    lines = ["usage: hyst-vsc COMMAND [ARGS...]", "", "commands:"]
    lines += [f"  {name:<{width}}  {help_}" for name, (_, help_) in COMMANDS.items()]
    lines += ["", "hyst-vsc COMMAND -h shows the options of a command."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Dispatch to a subcommand's ``main``; returns its exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(_usage())
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"hyst-vsc: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    module = importlib.import_module(COMMANDS[name][0])
    try:
        return int(module.main(rest) or 0)
    except SystemExit as done:  # argparse's -h and errors, in-process callers get the code
        code = done.code
        if code is None or isinstance(code, int):
            return int(code or 0)
        print(code, file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
