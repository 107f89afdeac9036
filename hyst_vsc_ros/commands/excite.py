"""``hyst-vsc excite PARAMS.yaml --out DIR``: an identification input, and the actuator's answer.

Builds the excitation sequence of docs/identification.md (full loops beyond the box's
worst corners, reversals inside [v4, v3], ramps of many speeds) at the file's
``control_rate_hz``, feeds it to the file's TRUE actuator (drawn from ``seed`` and the
``rho.*`` box, as the actuator node draws it) and writes

* ``DIR/excitation.csv``: ``t,v,u`` (what ``hyst-vsc identify`` reads, like a bench
  measurement);
* ``DIR/log/``: a run log with ``/v``, ``/u``, ``/actuator/state``; its configuration
  record holds the actuator's parameters, the TRUE hysteresis and the sequence
  (``excitation``).

``--measurement-noise DELTA`` adds uniform noise in [-DELTA, DELTA] to the recorded u
(a sensor's error; the TRUE u is in the CSV's ``u_true`` column).  On ROS the same
sequence comes from the ``exciter`` node.  Exit codes: 0 written, 1 written, but the
sequence does not complete its first full loop (too slow or too short: a warning says
so), 2 bad input (one line, nothing written).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from .. import experiment
from ..argtypes import non_negative_float, output_dir, positive_float, positive_int
from ..core.excitation import ExcitationError, ExcitationSpec, excitation
from ..core.hysteresis import ExtendedHysteresis
from ..core.identify_path import labels
from ..io.measurements import write_csv, write_record_log
from ..progress import ProgressBar
from ._common import check_outputs, command_parser, load_run, params_parent

#: Default length of an excitation [s] (20 s at 1 kHz: the identification targets).
DEFAULT_DURATION = 20.0


def build_spec(run, args) -> ExcitationSpec:
    """The spec of ``args`` for the file's box; ExcitationError or ConfigError."""
    box = experiment.uncertainty_box(run.params["actuator"])
    extra = {k: getattr(args, k) for k in ("v_min", "v_max", "inner_min", "inner_max",
                                           "speed_min", "speed_max", "reversals")
             if getattr(args, k) is not None}
    return ExcitationSpec.for_box(
        box, margin=args.margin,
        duration=DEFAULT_DURATION if args.duration is None else args.duration,
        rate_hz=1.0 / run.control_period, seed=args.seed,
        v0=float(run.value("actuator", "initial.v")), **extra)


def add_spec_arguments(ap) -> None:
    ap.add_argument("--seed", type=int, default=0, help="seed of the levels and speeds (0)")
    ap.add_argument("--margin", type=non_negative_float, default=0.5,
                    help="how far the loops go past the box's worst corners v4, v3 (0.5)")
    for name, what in (("v-min", "lowest input (default: min v4 of the box - margin)"),
                       ("v-max", "highest input (default: max v3 of the box + margin)"),
                       ("inner-min", "lowest reversal level (default: nominal v4)"),
                       ("inner-max", "highest reversal level (default: nominal v3)")):
        ap.add_argument(f"--{name}", type=float, default=None, help=what)
    ap.add_argument("--speed-min", type=positive_float, default=None,
                    help="slowest ramp, v units per s (1)")
    ap.add_argument("--speed-max", type=positive_float, default=None,
                    help="fastest ramp, v units per s (20)")
    ap.add_argument("--reversals", type=positive_int, default=None,
                    help="reversals per block (8)")


#: Samples fed to the actuator between two updates of the progress bar; an excitation
#: longer than 10 blocks shows one.
BLOCK = 100_000


def _answer(actuator: ExtendedHysteresis, v: np.ndarray) -> np.ndarray:
    """The actuator's outputs under the inputs ``v``: its own map, sample by sample, as
    the actuator node steps it (so that ``resim --actuator`` of the log is exact)."""
    bar = ProgressBar(len(v), label="actuator") if len(v) > 10 * BLOCK else None
    out = np.empty(len(v))
    for k in range(0, len(v), BLOCK):
        out[k:k + BLOCK] = actuator.run(v[k:k + BLOCK])
        if bar is not None:
            bar(min(k + BLOCK, len(v)))
    if bar is not None:
        bar.close()
    return out


def main(argv: list[str] | None = None) -> int:
    """``hyst-vsc excite``; exit code 0, or 2 for bad input (nothing written)."""
    ap = command_parser("hyst-vsc excite", __doc__, parents=[params_parent(
        force_help="overwrite an existing output",
        duration_help=f"seconds of excitation (default {DEFAULT_DURATION:g})")])
    ap.add_argument("--out", type=output_dir, required=True, help="output directory")
    add_spec_arguments(ap)
    ap.add_argument("--measurement-noise", type=non_negative_float, default=0.0,
                    metavar="DELTA", help="uniform noise bound added to the recorded u (0)")
    ap.add_argument("--noise-seed", type=int, default=0, help="seed of that noise (0)")
    args = ap.parse_args(argv)
    (out,) = check_outputs(ap, [args.out], args.force)
    run = load_run(ap, args)
    try:
        spec = build_spec(run, args)
        truth = run.true_hysteresis()
        actuator = experiment.make_actuator(run.params["actuator"], truth)
    except (ExcitationError, ValueError) as err:
        ap.error(f"{args.params}: {err}")
    t, v = excitation(spec)
    v0, u0 = actuator.state
    u_true = _answer(actuator, v)
    rng = np.random.default_rng(args.noise_seed)
    delta = float(args.measurement_noise)
    u = u_true + (rng.uniform(-delta, delta, len(u_true)) if delta > 0 else 0.0)
    lab = labels(truth.as_array(), v, u_true).astype(float)
    region = np.where(lab == 6, -1.0, lab)  # interior: topics.INTERIOR_CODE
    config = run.effective_config()
    config["excitation"] = spec.as_dict()
    config["measurement_noise"] = {"delta": delta, "seed": int(args.noise_seed)}
    config["initial_state"] = {"v": v0, "u": u0}
    out.mkdir(parents=True, exist_ok=True)
    try:  # the log first: its directory is made exclusively
        log = write_record_log(out / "log", t, v, u, config, region=region,
                               overwrite=args.force)
    except FileExistsError as err:  # checked free above: another command made it since
        ap.error(f"{err} (made by another command since this one started?); nothing "
                 f"overwritten")
    write_csv(out / "excitation.csv", t, v, u, {"u_true": u_true})
    lo, hi = float(np.min(v)), float(np.max(v))
    print(f"wrote {Path(out) / 'excitation.csv'} and {log}: {len(t)} samples, "
          f"{spec.duration:g} s at {spec.rate_hz:g} Hz, v in [{lo:.4g}, {hi:.4g}]"
          + (f", noise bound {delta:g}" if delta > 0 else ""))
    step = spec.speed_max / spec.rate_hz  # the most a ramp moves between two samples
    if lo > spec.v_min + step or hi < spec.v_max - step:  # the first full loop not done
        print(f"hyst-vsc excite: warning: the sequence reaches only v in [{lo:.4g}, "
              f"{hi:.4g}] of its full loop [{spec.v_min:.4g}, {spec.v_max:.4g}] in "
              f"{spec.duration:g} s: its ramps are too slow (--speed-min, --speed-max) or "
              f"it is too short (--duration) to pass the loop's corners, so identify "
              f"will miss lines", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
