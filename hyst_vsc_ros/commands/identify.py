"""``hyst-vsc identify INPUT --base PARAMS.yaml --out DIR [--noise DELTA]``: hysteresis from data.

INPUT is a run log of this package (its ``actuator/state`` v, u; e.g. from ``hyst-vsc
excite`` or a recording of the ``exciter`` node) or a CSV file with a header line
naming the columns ``t,v,u`` (seconds, command, output; other columns ignored).  The
ten parameters are estimated as docs/identification.md describes (classification of
each sample's segment, line fits, output-error refinement of the exact map); with
``--noise DELTA`` (a bound on |measurement error of u|) the guaranteed box of every
parameter consistent with the used samples.  Writes

* ``DIR/identified.yaml``: the ``--base`` parameter file with ``hysteresis.*`` = the
  box centre (or, without ``--noise``, the estimate) and ``rho.m_*``, ``rho.c_*`` = the
  box's half widths (without ``--noise``: the base file's, said on stderr); every other
  value copied; ``hyst-vsc certify DIR/identified.yaml`` runs on it as is;
* ``DIR/identify.json``: estimate, line fits, box, residuals, the samples used per line,
  the excitation spec and the TRUE parameters if the log has them;
* ``DIR/samples.csv``: per sample t, v, u, the identified map's u, its segment and
  whether it was used;
* ``DIR/identify.png``: the (v, u) plane and the residuals over time.

Exit codes: 0 written; 1 written, but the residuals exceed twice the noise bound (the
data are not this model within DELTA: a banner says so); 2 bad input or a line the data
do not visit (one line naming the rule, nothing written).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from .. import experiment
from ..argtypes import output_dir, params_file, positive_float
from ..core.hysteresis import PARAM_NAMES, HysteresisParams
from ..core.identify import LINES, Identification, IdentifyError, identify
from ..core.uncertainty import OFFSET_KEYS, SLOPE_KEYS
from ..io.measurements import MeasurementError, Record, read_record, write_csv
from ..io.yaml_config import node_params
from ._common import (
    check_outputs,
    command_parser,
    identified_sections,
    load_base,
    param_table,
    record_title,
    report_identified,
    truth_summary,
    write_identified,
)


def _ranges(idx: np.ndarray) -> list[list[int]]:
    """Sorted indices as half-open index ranges [[k0, k1), ...]."""
    if idx.size == 0:
        return []
    cut = np.flatnonzero(np.diff(idx) > 1)
    starts = np.r_[idx[0], idx[cut + 1]]
    ends = np.r_[idx[cut], idx[-1]] + 1
    return [[int(a), int(b)] for a, b in zip(starts, ends, strict=True)]


def identified_values(ident: Identification) -> tuple[dict[str, float], dict[str, float]]:
    """(hysteresis.* values, rho.* values) to write; rho empty without a box."""
    if ident.box is None:
        return ({f"hysteresis.{k}": v for k, v in ident.params.as_dict().items()}, {})
    box = ident.uncertainty_box()
    hyst = {f"hysteresis.{k}": v for k, v in box.nominal.as_dict().items()}
    rho = {f"rho.m_{j}": box.rho_m[j] for j in SLOPE_KEYS}
    rho.update({f"rho.c_{j}": box.rho_c[j] for j in OFFSET_KEYS})
    return hyst, rho


def summary(record: Record, ident: Identification, seconds: float) -> dict[str, Any]:
    """The content of identify.json."""
    est = ident.estimate
    data: dict[str, Any] = {
        "input": record.source, "kind": record.kind, "samples": len(record),
        "warnings": record.warnings,
        "duration_s": float(record.t[-1]), "seconds": seconds, "noise": ident.noise,
        "margin_v": ident.margin,
        "estimate": est.as_dict(),
        "estimate_is": "box centre" if ident.box is not None else "least-squares fit",
        "fit": ident.params.as_dict(), "line_fit": ident.params_lines.as_dict(),
        "derived": {"v1": est.v1, "v2": est.v2, "v3": est.v3, "v4": est.v4,
                    "c_s": est.c_s, "c_i": est.c_i},
        "residual": {"rms": float(np.sqrt(np.mean(ident.residual ** 2))),
                     "max_abs": float(np.max(np.abs(ident.residual)))},
        "refine": ident.refine, "notes": ident.notes,
        "excitation": record.config.get("excitation"),
        "samples_per_line": {
            name: {"count": len(ident.samples(name)),
                   "ranges": _ranges(ident.samples(name))} for name in LINES},
        "not_used": int((~ident.used).sum()),
    }
    if ident.box is not None:
        data["box"] = {k: list(v) for k, v in ident.box.items()}
        data["half_width"] = {k: 0.5 * (hi - lo) for k, (lo, hi) in ident.box.items()}
        data["line_sets"] = {k: s.as_dict() for k, s in (ident.line_sets or {}).items()}
    truth = record.config.get("true_hysteresis")
    if truth:
        p = HysteresisParams.from_mapping(truth)
        data["truth"] = truth_summary(p.as_dict(), est.as_dict(), ident.params.as_dict(),
                                      ident.contains(p) if ident.box is not None else None)
    return data


def main(argv: list[str] | None = None) -> int:
    """``hyst-vsc identify``; exit code 0, 1 (residuals beyond 2 delta) or 2 (bad input)."""
    ap = command_parser("hyst-vsc identify", __doc__)
    ap.add_argument("input", help="run log (bag directory or .mcap) or CSV with header t,v,u")
    ap.add_argument("--out", type=output_dir, required=True, help="output directory")
    ap.add_argument("--base", type=params_file, required=True,
                    help="parameter file the rest of identified.yaml is copied from")
    ap.add_argument("--noise", type=positive_float, default=None, metavar="DELTA",
                    help="bound on |measurement error of u|: compute the guaranteed box")
    ap.add_argument("--no-refine", action="store_true",
                    help="skip the output-error refinement (line fits only)")
    ap.add_argument("--no-plot", action="store_true", help="do not write identify.png")
    ap.add_argument("--force", action="store_true", help="overwrite an existing output")
    args = ap.parse_args(argv)
    (out,) = check_outputs(ap, [args.out], args.force)
    base, prior = load_base(ap, args.base, lambda base: experiment.hysteresis_nominal(
        node_params(base, "controller")))
    try:
        record = read_record(args.input)
    except MeasurementError as err:
        ap.error(str(err))
    start = time.perf_counter()
    print(f"identifying from {args.input}: {len(record)} samples over "
          f"{record.t[-1]:.3g} s ...", file=sys.stderr)
    try:
        ident = identify(record.v, record.u, noise=args.noise, prior=prior,
                         refine=not args.no_refine)
    except IdentifyError as err:
        ap.error(f"{args.input}: {err}")
    hyst, rho = identified_values(ident)
    sections = identified_sections(ap, args, base, {**hyst, **rho})
    seconds = time.perf_counter() - start
    data = summary(record, ident, seconds)
    banner = ""
    if args.noise is not None and data["residual"]["max_abs"] > 2 * args.noise:
        banner = (f"residuals up to {data['residual']['max_abs']:.3g} exceed twice the noise "
                  f"bound {args.noise:g}: the data are not this hysteresis model within "
                  f"delta (wrong bound, drift, or another model); do not trust the box")
    data["consistent"] = not banner
    write_identified(out, "hyst-vsc identify", args, sections, f"{len(record)} samples",
                     "hysteresis.* = " + (
                         "the guaranteed box's centre, rho.m_*/rho.c_* its half widths for "
                         f"the noise bound {args.noise:g}" if ident.box is not None else
                         "the estimate; rho.* copied from the base (no --noise: no box)"),
                     "identify.json", data)
    v0, u0 = record.v, record.u
    write_csv(out / "samples.csv", record.t, v0, u0, {
        "u_identified": u0 - ident.residual,
        "segment": ident.segment.astype(float), "used": ident.used.astype(float)})
    if not args.no_plot:
        from ..plotting.identify import identify_figure

        truth = record.config.get("true_hysteresis")
        identify_figure(record.t, record.v, record.u, ident, out / "identify.png",
                        title=record_title(record, f"hyst-vsc identify: "
                                                   f"{Path(args.input).name}"
                                           + (f", noise bound {args.noise:g}"
                                              if args.noise else "")),
                        banner=banner,
                        truth=HysteresisParams.from_mapping(truth) if truth else None,
                        base_rho=_base_rho(base))
    _print_table(ident, data)
    return report_identified(
        "hyst-vsc identify", out, ["identified.yaml", "identify.json", "samples.csv"]
        + ([] if args.no_plot else ["identify.png"]), seconds, banner,
        "" if ident.box is not None else "no --noise given: identified.yaml keeps the base "
        "file's rho.*; give a bound on the measurement error to get a guaranteed box",
        record.warnings)


def _base_rho(base: dict[str, dict[str, Any]]) -> dict[str, float]:
    p = node_params(base, "controller")
    return {k: float(p.get(f"rho.{k}", experiment.SPECS[f"rho.{k}"].default))
            for k in PARAM_NAMES}


def _print_table(ident: Identification, data: dict[str, Any]) -> None:
    rows = param_table("centre" if ident.box else "estimate",
                       {k: getattr(ident.estimate, k) for k in PARAM_NAMES}, ident.box)
    rows.append("samples used per line: " + ", ".join(
        f"{k} {v['count']}" for k, v in data["samples_per_line"].items())
        + f"; not used {data['not_used']} (interior or within {ident.margin:.3g} of a corner)")
    res = data["residual"]
    rows.append(f"residual rms {res['rms']:.3g}, max {res['max_abs']:.3g}")
    print("\n".join(rows))


if __name__ == "__main__":
    sys.exit(main())
