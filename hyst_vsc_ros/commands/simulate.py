"""``hyst-vsc simulate PARAMS.yaml --out DIR``: the run of a parameter file, offline.

Builds the same objects the three nodes build from the same file, closes the loop in
one process (RK4 plant, exact hysteresis, the law at the controller's rate) and writes
``DIR/log/`` (a ROS 2 bag in the run-log layout, simulated time stamps) plus the report
of :mod:`hyst_vsc_ros.commands.report` (``DIR/report.png``, ``DIR/report.json``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ..experiment import ConfigError
from ..io.runlog import write_sim_log
from ..offline import Run
from ._common import add_set_argument, fail, output_path, parse_set


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="hyst-vsc simulate", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("params", help="ROS 2 parameter file, e.g. config/fig3.yaml")
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--duration", type=float, default=None, help="seconds (file's default)")
    ap.add_argument("--force", action="store_true", help="overwrite an existing output")
    ap.add_argument("--no-report", action="store_true", help="only write the log")
    add_set_argument(ap)
    args = ap.parse_args(argv)
    try:
        out = output_path(args.out, args.force)
        run = Run.from_file(args.params, parse_set(args.set))
    except (ConfigError, ValueError, FileExistsError, argparse.ArgumentTypeError) as err:
        return fail("hyst-vsc simulate", err)
    start = time.perf_counter()
    print(f"simulating {args.params} ({run.duration if args.duration is None else args.duration}"
          f" s at {1 / run.control_period:g} Hz) ...", file=sys.stderr)
    res = run.simulate(args.duration)
    out.mkdir(parents=True, exist_ok=True)
    log = write_sim_log(res, out / "log", run.effective_config(), overwrite=args.force)
    print(f"wrote {log} ({len(res.t)} control samples, {time.perf_counter() - start:.1f} s)")
    if args.no_report:
        return 0
    from .report import report

    report(log, out, force=args.force, title=f"offline: {Path(args.params).name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
