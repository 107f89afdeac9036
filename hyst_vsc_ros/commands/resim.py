"""``hyst-vsc resim LOG --actuator | --controller [--set NAME=VALUE ...]``: re-simulate a log.

LOG is a run log (bag directory or ``.mcap`` file) of a ROS run (recorder) or of an
offline run (``hyst-vsc simulate``); everything comes from the log itself.  ROS-free.

``--actuator``
    The recorded inputs (``--source auto``: the ``/actuator/state`` rows; ``topics``:
    ``/v`` and ``/u``) into a fresh actuator with the logged TRUE parameters, its outputs
    compared with the recorded u.  The actuator is the run's truth: it cannot be edited.
``--controller``
    The recorded states of each ``/controller/diagnostics`` row into a fresh controller
    with the log's parameters and the ``--set`` edits (e.g. ``--set lambda=5``), step by
    step as the node does, recorded live parameter changes applied as the node applied
    them; its v compared with the recorded v.  Open loop: the states are the recorded ones.

Output: a table on stdout and ``OUT/resim.json`` (one entry per mode; the same mode is
replaced only with ``--force``; OUT defaults to the log's directory); ``--plot`` adds
``OUT/resim_<mode>.png``.  An incomplete log is said so (stderr, JSON, PNG banner).
Exit codes: 0; 1 when a re-simulation without ``--set`` does not reproduce the log within
``--tolerance`` (default 0) or its retune counts differ, or with ``--set --check`` when the
difference exceeds ``--tolerance``; 2 on errors (unreadable, foreign or incomplete logs,
bad edits, an output that exists).  The re-simulation itself:
:mod:`hyst_vsc_ros.studies.resim`; in full: docs/user-guide.md ("resim").
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from ..argtypes import non_negative_float, output_dir
from ..experiment import ConfigError
from ..io.bag import BagError
from ..studies.resim import resim_actuator, resim_controller
from ._common import add_set_argument, command_parser, fail, output_path, parse_set
from .resim_output import check_existing, compare, plot, write_json

__all__ = ["main"]


def _checked(args: argparse.Namespace, edits: dict[str, Any]) -> bool:
    """Whether the difference is checked against ``--tolerance``: with ``--check``, and
    always for a re-simulation without edits, which claims the recorded run."""
    return args.check or not edits


def main(argv: list[str] | None = None) -> int:
    """``hyst-vsc resim``; exit code 0, 1 (not reproduced within the tolerance) or 2."""
    ap = command_parser("hyst-vsc resim", __doc__)
    ap.add_argument("log", help="bag directory or .mcap file")
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument("--actuator", action="store_true",
                      help="recorded v into a fresh actuator, compared with the recorded u")
    mode.add_argument("--controller", action="store_true",
                      help="recorded states into a fresh controller, compared with the "
                           "recorded v")
    add_set_argument(ap)
    ap.add_argument("--source", choices=("auto", "state", "topics"), default="auto",
                    help="--actuator: the /actuator/state rows (state), /v and /u (topics) "
                         "or state if the log has it (auto, default)")
    ap.add_argument("--out", type=output_dir, default=None,
                    help="output directory (default: beside the log)")
    ap.add_argument("--plot", action="store_true", help="also write resim_<mode>.png")
    ap.add_argument("--force", action="store_true",
                    help="overwrite earlier results of this mode (resim.json entry, PNG) "
                         "or a resim.json of another log")
    ap.add_argument("--check", action="store_true",
                    help="with --set: exit 1 if the largest difference exceeds --tolerance "
                         "(without --set the check is always made)")
    ap.add_argument("--tolerance", type=non_negative_float, default=0.0,
                    help="largest |difference| accepted (default 0: exactly equal)")
    args = ap.parse_args(argv)
    prog = "hyst-vsc resim"
    mode_name = "actuator" if args.actuator else "controller"
    log = Path(args.log)
    out = Path(args.out) if args.out else log.parent
    png = out / f"resim_{mode_name}.png"
    try:  # the edits and every output checked before the work
        edits = parse_set(args.set)
        if args.actuator and edits:
            raise ConfigError("--set edits the controller (with --controller); the "
                              "actuator's parameters are the recorded truth")
        check_existing(out / "resim.json", str(log), mode_name, args.force)
        output_path(out / "resim.json", force=True)
        if args.plot:
            output_path(png, args.force)
    except (ConfigError, OSError, argparse.ArgumentTypeError) as err:
        return fail(prog, err)
    try:
        if args.actuator:
            result = resim_actuator(args.log, args.source)
        else:
            result = resim_controller(args.log, edits)
        out.mkdir(parents=True, exist_ok=True)
        write_json(result, out / "resim.json", args.force)
        written = [out / "resim.json"]
        if args.plot:
            plot(result, png, banner=result["completeness"]["banner"])
            written.append(png)
    except (BagError, ConfigError, ValueError, FileExistsError, OSError,
            argparse.ArgumentTypeError) as err:
        return fail(prog, err)
    print(compare(result))
    for warning in result["warnings"]:
        print(f"warning: {warning}", file=sys.stderr)
    print("wrote " + " and ".join(str(p) for p in written))
    if _checked(args, edits):
        failed = []
        for name, st in result["comparisons"].items():
            worst = st["max_abs_diff"] + (math.inf if st["nonfinite_mismatch"] else 0.0)
            if name == "retunes" and st["differing_steps"]:  # counts: exactly or not at all
                failed.append(f"the retunes counted differ in {st['differing_steps']} steps")
            elif name not in ("segment", "retunes") and worst > args.tolerance:
                failed.append(f"{name}: max |diff| {worst:.4g} > tolerance "
                              f"{args.tolerance:g}")
        if failed:
            what = "check failed" if edits else "the recorded run is not reproduced"
            print(f"{prog}: {what}: {'; '.join(failed)}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
