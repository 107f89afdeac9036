"""``hyst-vsc plot-loop --out loop.png``: the hysteresis characteristic and the exact path
of an input.

    hyst-vsc plot-loop --out loop.png [--signal sine|decaying|none|FILE.csv]
        [--preset section5|backlash|deadzone] [--m_r X --c_t Y ...] [--box] [--force]

Writes a PNG of the loop (the six lines r, l, t, b, s, i, the corners P1..P4,
optionally the worst-case corner intervals of the uncertainty box) with the exact path
the actuator traces under the input, and prints the path of the file.  A CSV signal
gives one sample per row (the last column, e.g. ``t,v`` or ``v``).  An existing file
is only replaced with ``--force``.  Exit codes: 0 written, 2 bad input (nothing
written).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..argtypes import (
    CommandParser,
    finite_float,
    int_in,
    non_negative_float,
    output_file,
)
from ..core.hysteresis import PARAM_NAMES, HysteresisError, HysteresisParams
from ..core.hysteresis_path import make_signal
from ..core.uncertainty import UncertaintyBox, UncertaintyError
from ..params_spec import BOUND_MAX
from ._common import check_outputs, command_parser

__all__ = ["PRESETS", "main", "read_signal_csv"]

PROG = "hyst-vsc plot-loop"
#: Most samples of an input, generated or read (a figure shows a few thousand at most;
#: 10^5 samples draw in about 10 s, 10^6 took a minute, 10^7 ten).
MAX_SAMPLES = 100_000
#: Most samples a cycle of ``--cycles`` needs at least (fewer: the drawn path aliases).
MIN_SAMPLES_PER_CYCLE = 2

#: Parameter sets of ``--preset``.  The backlash uses a small c_t = -c_b so that the flat
#: top and bottom are visible; the model equals a play operator while |u| < 1.5.
PRESETS: dict[str, HysteresisParams] = {
    "section5": HysteresisParams.section5(),
    "backlash": HysteresisParams.backlash(1.0, -0.5, 0.5, u_max=1.5),
    "deadzone": HysteresisParams.dead_zone(m_s=1.0, m_i=1.5, c_l=-0.5, c_r=0.5),
}


def read_signal_csv(path: str | Path) -> np.ndarray:
    """Input samples from a CSV file: the last column of each row (e.g. ``t,v`` or ``v``).

    Blank lines and ``#`` comments are skipped, as are header rows before the first
    number.  Raises ValueError naming the file and line for anything else.
    """
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path} is a directory, expected a CSV file")
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a text file (not UTF-8), expected CSV") from None
    values: list[float] = []
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        field = line.replace(";", ",").replace("\t", ",").split(",")[-1].strip()
        try:
            values.append(float(field))
        except ValueError:
            if values:
                raise ValueError(f"{path}:{n}: not a number: {field!r}") from None
    if not values:
        raise ValueError(f"{path}: no input samples found")
    if len(values) > MAX_SAMPLES:
        raise ValueError(f"{path}: {len(values):,} samples; plot-loop draws at most "
                         f"{MAX_SAMPLES:,} (plot a part of the record)")
    return np.array(values)


def _check_signal(signal: np.ndarray, what: str) -> None:
    """Every sample finite and within the range of ``initial.v`` (±BOUND_MAX)."""
    bad = np.flatnonzero(~(np.abs(signal) <= BOUND_MAX))
    if bad.size:
        k = int(bad[0])
        rule = "finite" if not np.isfinite(signal[k]) else f"of magnitude <= {BOUND_MAX:g}"
        raise ValueError(f"sample {k + 1} of {what} must be {rule}, got {signal[k]:g} "
                         f"({bad.size:,} such)")


def _check_overrides(overrides: dict[str, float]) -> None:
    """Each ``--m_r ...`` within the range of its ``hysteresis.*`` parameter."""
    from ..experiment import ConfigError, checked_value

    for name, value in overrides.items():
        try:
            checked_value({f"hysteresis.{name}": value}, f"hysteresis.{name}")
        except ConfigError as err:
            raise ValueError(f"argument --{name}: {err}") from None


def _parser() -> CommandParser:
    ap = command_parser(PROG, __doc__)
    ap.add_argument("--out", type=output_file(".png"), required=True, help="PNG file to write")
    ap.add_argument("--force", action="store_true", help="overwrite an existing file")
    ap.add_argument("--preset", choices=sorted(PRESETS), default="section5",
                    help="parameter set (default section5: m_s = m_i = 1)")
    ap.add_argument("--signal", default="decaying",
                    help="sine, decaying (default), none, or a CSV file of samples")
    ap.add_argument("--samples", type=int_in(2, MAX_SAMPLES, "samples"), default=400,
                    help=f"samples of sine/decaying (2 .. {MAX_SAMPLES:,})")
    ap.add_argument("--cycles", type=non_negative_float, default=None,
                    help="cycles of sine/decaying")
    ap.add_argument("--v0", type=finite_float, default=None,
                    help="initial input (default: 1st sample)")
    ap.add_argument("--u0", type=finite_float, default=None,
                    help="initial output (default: middle of Sigma_B; projected onto it)")
    ap.add_argument("--box", action="store_true",
                    help="draw the worst-case corner ranges of the uncertainty box")
    ap.add_argument("--rel-m", type=non_negative_float, default=0.15,
                    help="box: relative bound on m_j")
    ap.add_argument("--rel-c", type=non_negative_float, default=0.35,
                    help="box: relative bound on c_j")
    ap.add_argument("--no-inset", action="store_true", help="omit the v_k, u_k inset")
    ap.add_argument("--title", default=None)
    ap.add_argument("--dpi", type=int_in(10, 1200, "dots per inch"), default=130,
                    help="resolution of the PNG (10 .. 1200, default 130)")
    group = ap.add_argument_group("parameter overrides (applied to the preset)")
    for name in PARAM_NAMES:
        group.add_argument(f"--{name}", type=finite_float, default=None, metavar="X")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """``hyst-vsc plot-loop``; exit code 0, or 2 for bad input (nothing written)."""
    ap = _parser()
    args = ap.parse_args(None if argv is None else list(argv))
    (out,) = check_outputs(ap, [args.out], args.force)
    overrides = {k: getattr(args, k) for k in PARAM_NAMES if getattr(args, k) is not None}
    try:
        _check_overrides(overrides)
        for name in ("v0", "u0"):
            value = getattr(args, name)
            if value is not None and abs(value) > BOUND_MAX:
                raise ValueError(f"argument --{name}: must be of magnitude <= "
                                 f"{BOUND_MAX:g} (the range of initial.v), got {value:g}")
    except ValueError as exc:
        ap.error(str(exc))
    try:
        params = PRESETS[args.preset].replace(**overrides)
    except HysteresisError as exc:
        ap.error(f"invalid hysteresis parameters: {exc}")
    signal: np.ndarray | None = None
    try:
        if args.signal in ("sine", "decaying"):
            if args.cycles is not None and args.cycles * MIN_SAMPLES_PER_CYCLE > args.samples:
                raise ValueError(
                    f"argument --cycles: {args.cycles:g} cycles in {args.samples:,} samples "
                    f"would alias; at most --samples / {MIN_SAMPLES_PER_CYCLE} = "
                    f"{args.samples / MIN_SAMPLES_PER_CYCLE:g}")
            signal = make_signal(args.signal, params, args.samples, args.cycles)
        elif args.signal != "none":
            signal = read_signal_csv(args.signal)
            _check_signal(signal, f"the input signal {args.signal}")
    except ValueError as exc:
        ap.error(str(exc))
    box = None
    if args.box:
        try:
            box = UncertaintyBox.relative(params, args.rel_m, args.rel_c)
        except UncertaintyError as exc:
            ap.error(f"invalid uncertainty box: {exc}")

    from ..plotting.loop import loop_figure

    source = "" if signal is None else f", {len(signal)} samples of a {args.signal} input"
    if signal is not None and args.signal not in ("sine", "decaying"):
        source = f", {len(signal)} samples from {Path(args.signal).name}"
    preset = args.preset + (" (modified)" if overrides else "")
    title = args.title or f"Extended hysteresis — {preset}{source}"
    values = ", ".join(f"{k}={getattr(params, k):.4g}" for k in PARAM_NAMES)
    label = f"path ({args.signal if len(args.signal) < 20 else 'CSV'})"
    try:
        fig = loop_figure(params, signal, box=box, v0=args.v0, u0=args.u0, label=label,
                          inset=not args.no_inset, title=f"{title}\n{values}",
                          unit="N·m" if args.preset == "section5" else "plant input unit")
    except HysteresisError as exc:
        ap.error(str(exc))
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=args.dpi)
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
