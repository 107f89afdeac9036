"""``hyst-vsc simulate PARAMS.yaml --out DIR``: the run of a parameter file, offline.

Builds the same objects the three nodes build from the same file, closes the loop in
one process (RK4 plant, exact hysteresis, the law at the controller's rate) and writes
``DIR/log/`` (a ROS 2 bag in the run-log layout, simulated time stamps) plus what
``hyst-vsc report`` writes for it (``DIR/report.png``, ``DIR/report.json``).  Exit
codes: 0 written, 2 bad input (one line on stderr, nothing written), 130 Ctrl-C (the
log written so far says that it was interrupted; no report).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from ..argtypes import output_dir
from ..io.runlog import write_sim_log
from ..progress import ProgressBar, end_open_line
from ._common import check_outputs, command_parser, load_run, params_parent

#: Runs with more control samples than this show a progress bar while the log is written
#: (about 1 s of writing).
BAR_SAMPLES = 10_000


def main(argv: list[str] | None = None) -> int:
    """``hyst-vsc simulate``; exit code 0, or 2 for bad input (nothing written)."""
    ap = command_parser("hyst-vsc simulate", __doc__,
                       parents=[params_parent(force_help="overwrite an existing output")])
    ap.add_argument("--out", type=output_dir, required=True, help="output directory")
    ap.add_argument("--no-report", action="store_true", help="only write the log")
    args = ap.parse_args(argv)
    (out,) = check_outputs(ap, [args.out], args.force)
    run = load_run(ap, args)
    duration = run.duration if args.duration is None else args.duration
    start = time.perf_counter()
    print(f"simulating {args.params} ({duration:g} s at {1 / run.control_period:g} Hz) ...",
          file=sys.stderr)
    res = run.simulate(duration)
    out.mkdir(parents=True, exist_ok=True)
    bar = ProgressBar(len(res.t), label="writing the log") if len(res.t) > BAR_SAMPLES else None
    try:
        log = write_sim_log(res, out / "log", run.effective_config(), overwrite=args.force,
                            progress=bar)
    except FileExistsError as err:  # checked free above: another command made it since
        end_open_line()
        ap.error(f"{err} (made by another command since this one started?); nothing "
                 f"overwritten")
    except KeyboardInterrupt:
        end_open_line()
        print(f"hyst-vsc simulate: interrupted (Ctrl-C): {out / 'log'} holds the first part "
              f"of the run and says so (report names it INCOMPLETE); no report written",
              file=sys.stderr)
        return 130
    if bar is not None:
        bar.close()
    print(f"wrote {log} ({len(res.t)} control samples, {time.perf_counter() - start:.1f} s)")
    if args.no_report:
        return 0
    from .report import report

    report(log, out, force=args.force, title=f"offline: {Path(args.params).name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
