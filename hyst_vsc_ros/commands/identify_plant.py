"""``hyst-vsc identify-plant INPUT --base PARAMS.yaml --out DIR [--noise-x2 D ...]``: the plant.

INPUT is a run log of this package (its ``joint_states``: stamp, x1 = position, x2 =
velocity, and the effort, the u the plant applied before each state) or a CSV file with
a header line naming the columns ``t,x1,x2,u`` (seconds, the two states, and the input
held from that row's t to the next row's; other columns ignored).  The model is the
base file's ``plant.model``; its parameters are estimated by windowed strips
(docs/identification.md, "The plant"), and with noise bounds (``--noise-x1``,
``--noise-x2``, ``--noise-u``: bounds on |measurement error|; any one of them asks for
the box, the others default to 0) the guaranteed box of every parameter consistent
with the record.  Writes

* ``DIR/identified.yaml``: the ``--base`` file with ``plant.<p>`` = the box centre (or,
  without noise bounds, the fit) and ``rho.<p>`` = the box's half widths (without: the
  base file's, said on stderr); every other value copied;
* ``DIR/identify_plant.json``: fit, box, the error budget of the strips, the truth if
  the log has it;
* ``DIR/identify_plant.png``: the record and the box on the scale of the prior box.

Exit codes: 0 written; 1 written, but the result is not to be trusted (a wall-clock
log, whose u does not change at the samples; a box beyond the magnitudes its error
terms assumed): a banner says why; 2 bad input (one line naming the rule, nothing
written).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from .. import experiment
from ..argtypes import non_negative_float, output_dir, params_file, positive_float
from ..core.identify_plant import (
    DEFAULT_WINDOWS,
    PlantIdentification,
    PlantIdentifyError,
    identify_plant,
)
from ..io.measurements import MeasurementError, PlantRecord, read_plant_record
from ..io.yaml_config import node_params
from . import _common as common


def _windows(text: str) -> tuple[int, ...]:
    try:
        out = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected window lengths like 1,4,16, got "
                                         f"{text!r}") from None
    if not out or min(out) < 1:
        raise argparse.ArgumentTypeError(f"window lengths must be integers >= 1, got {text!r}")
    return out


def summary(record: PlantRecord, ident: PlantIdentification, model: str,
            seconds: float) -> dict[str, Any]:
    """The content of identify_plant.json."""
    data: dict[str, Any] = {
        "input": record.source, "kind": record.kind, "samples": len(record),
        "warnings": record.warnings, "duration_s": float(record.t[-1]), "seconds": seconds,
        "model": model,
        "noise": ident.noise, "windows": list(ident.windows), "strips": ident.strips,
        "lp_rows": ident.constraints,
        "estimate": ident.estimate,
        "estimate_is": "box centre" if ident.box is not None else "least-squares fit",
        "fit": ident.fit, "residual_rms": ident.residual_rms,
        "jerk_bound": ident.jerk_bound, "error_budget": ident.budget,
        "magnitude_assumed": ident.magnitude, "notes": ident.notes,
    }
    if ident.box is not None:
        data["box"] = {k: list(v) for k, v in ident.box.items()}
        data["half_width"] = ident.half_widths()
    truth = record.config.get("true_plant")
    if truth and set(ident.names) <= set(truth):
        data["truth"] = common.truth_summary(
            {k: float(truth[k]) for k in ident.names}, ident.estimate, ident.fit,
            ident.contains(truth) if ident.box is not None else None)
    return data


def main(argv: list[str] | None = None) -> int:
    """``hyst-vsc identify-plant``; exit code 0, 1 (not to be trusted) or 2 (bad input)."""
    ap = common.command_parser("hyst-vsc identify-plant", __doc__)
    ap.add_argument("input", help="run log (bag directory or .mcap) or CSV with header "
                                  "t,x1,x2,u")
    ap.add_argument("--out", type=output_dir, required=True, help="output directory")
    ap.add_argument("--base", type=params_file, required=True,
                    help="parameter file: the plant model, its prior box (plant.*, rho.*) "
                         "and the rest of identified.yaml")
    for name in ("x1", "x2", "u"):
        ap.add_argument(f"--noise-{name}", type=non_negative_float, default=None,
                        metavar="DELTA", help=f"bound on |measurement error of {name}|")
    ap.add_argument("--windows", type=_windows, default=DEFAULT_WINDOWS, metavar="M,M,...",
                    help="window lengths in samples (default "
                         f"{','.join(map(str, DEFAULT_WINDOWS))})")
    ap.add_argument("--jerk-bound", type=positive_float, default=None, metavar="J",
                    help="bound on |x2'''| between samples (default: 4x the fitted model's "
                         "in each interval)")
    ap.add_argument("--no-plot", action="store_true", help="do not write identify_plant.png")
    ap.add_argument("--force", action="store_true", help="overwrite an existing output")
    args = ap.parse_args(argv)
    (out,) = common.check_outputs(ap, [args.out], args.force)
    base, (plant, prior_rho, model) = common.load_base(ap, args.base, _prior)
    try:
        record = read_plant_record(args.input)
    except MeasurementError as err:
        ap.error(str(err))
    logged = record.config.get("params", {}).get("plant", {}).get("plant.model")
    if logged is not None and logged != model:
        ap.error(f"{args.input} is a run of a {logged} plant (its logged configuration); "
                 f"--base {args.base} names plant.model {model}: identify it with a base "
                 f"file of the same model")
    if min(args.windows) > len(record) - 1:
        ap.error(f"argument --windows: every window is longer than the record: the "
                 f"shortest is {min(args.windows):,} samples, {args.input} has "
                 f"{len(record) - 1:,} intervals")
    noise = [args.noise_x1, args.noise_x2, args.noise_u]
    with_box = any(d is not None for d in noise)
    d1, d2, du = (float(d or 0.0) for d in noise)
    start = time.perf_counter()
    print(f"identifying the {model} plant from {args.input}: {len(record)} samples over "
          f"{record.t[-1]:.3g} s ...", file=sys.stderr)
    try:
        ident = identify_plant(plant, record.t, record.x, record.u,
                               noise_x=(d1, d2) if with_box else None, noise_u=du,
                               prior_rho=prior_rho, windows=args.windows,
                               jerk_bound=args.jerk_bound)
    except PlantIdentifyError as err:
        ap.error(f"{args.input}: {err}")
    values = {f"plant.{k}": v for k, v in ident.estimate.items()}
    if ident.box is not None:
        values.update({f"rho.{k}": v for k, v in ident.half_widths().items()})
    sections = common.identified_sections(ap, args, base, values)
    seconds = time.perf_counter() - start
    data = summary(record, ident, model, seconds)
    reasons = list(ident.notes)
    clock = record.config.get("params", {}).get("plant", {}).get("clock")
    if clock == "wall":
        reasons.append("a wall-clock run: its u changes when it arrives, not at the "
                       "samples, so the held-u model of the strips does not hold")
    banner = "; ".join(reasons)
    data["consistent"] = not banner
    common.write_identified(
        out, "hyst-vsc identify-plant", args, sections, f"{len(record)} samples, model {model}",
        "plant.* = " + ("the guaranteed box's centre, rho.* its half widths for the noise "
                        f"bounds x1 {d1:g}, x2 {d2:g}, u {du:g}" if ident.box is not None
                        else "the fit; rho.* copied from the base (no noise bounds: no box)"),
        "identify_plant.json", data)
    if not args.no_plot:
        from ..plotting.identify_plant import identify_plant_figure

        truth = data.get("truth", {}).get("params")
        identify_plant_figure(
            record.t, record.x, record.u, ident, plant.params(), prior_rho,
            out / "identify_plant.png", banner=banner, truth=truth,
            title=common.record_title(
                record, f"hyst-vsc identify-plant: {Path(args.input).name} ({model})"
                + (f", noise bounds x1 {d1:g}, x2 {d2:g}, u {du:g}" if with_box else "")))
    _print_table(ident, prior_rho)
    return common.report_identified(
        "hyst-vsc identify-plant", out, ["identified.yaml", "identify_plant.json"]
        + ([] if args.no_plot else ["identify_plant.png"]), seconds, banner,
        "" if ident.box is not None else "no noise bounds given: identified.yaml keeps the "
        "base file's rho.*; give bounds on the measurement errors (--noise-x1/-x2/-u) to "
        "get a guaranteed box", record.warnings)


def _prior(base: dict[str, dict[str, Any]]) -> tuple[Any, dict[str, float], str]:
    """The base file's nominal plant, its prior box (rho.*) and its model name."""
    flat = node_params(base, "plant")
    return (experiment.plant_nominal(flat), experiment.plant_bounds(flat),
            str(flat.get("plant.model", experiment.SPECS["plant.model"].default)))


def _print_table(ident: PlantIdentification, prior_rho: dict[str, float]) -> None:
    rows = common.param_table("centre" if ident.box else "fit",
                              {k: ident.estimate[k] for k in ident.names}, ident.box, 8,
                              prior_rho)
    if ident.box:
        b = ident.budget
        rows.append(f"{ident.strips} strips (windows {','.join(map(str, ident.windows))}); "
                    f"largest half width terms: end points {b['end_points']:.3g}, "
                    f"truncation {b['truncation']:.3g}, model terms {b['model_terms']:.3g}")
    print("\n".join(rows))


if __name__ == "__main__":
    sys.exit(main())
