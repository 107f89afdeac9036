"""``hyst-vsc figures PARAMS.yaml --out PNG``: the paper's figures from an offline run.

* default: the four panels of Fig. 3 — (a) states, (b) v, (c) u, (d) the (v, u) plane
  with the TRUE characteristic and the points used by the controller;
* ``--fig4``: the Fig. 4 comparison of the same file with its boundary layer ε and
  with ε = 0 (pure switching).
"""

from __future__ import annotations

import argparse
import sys

from ..experiment import ConfigError
from ..offline import Run
from ._common import add_set_argument, fail, output_path, parse_set


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="hyst-vsc figures", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("params", help="ROS 2 parameter file, e.g. config/fig3.yaml")
    ap.add_argument("--out", required=True, help="PNG to write")
    ap.add_argument("--fig4", action="store_true",
                    help="compare with and without boundary layer (Fig. 4)")
    ap.add_argument("--duration", type=float, default=None, help="seconds (file's default)")
    ap.add_argument("--force", action="store_true", help="overwrite an existing PNG")
    add_set_argument(ap)
    args = ap.parse_args(argv)
    try:
        out = output_path(args.out, args.force)
        run = Run.from_file(args.params, parse_set(args.set))
    except (ConfigError, ValueError, FileExistsError, argparse.ArgumentTypeError) as err:
        return fail("hyst-vsc figures", err)
    from ..plotting import figures

    print(f"simulating {args.params} offline ...", file=sys.stderr)
    res = run.simulate(args.duration)
    lam = run.value("controller", "lambda")
    eps = run.value("controller", "epsilon")
    law = run.value("controller", "law")
    if args.fig4:
        eps_on = eps if eps > 0 else 0.05
        with_bl = Run.from_file(args.params, {**run.overrides, "epsilon": eps_on})
        without = Run.from_file(args.params, {**run.overrides, "epsilon": 0.0})
        path = figures.compare_boundary_layer(
            with_bl.simulate(args.duration), without.simulate(args.duration),
            run.true_hysteresis(), out,
            title=f"{law}, λ = {lam:g}: ε = {eps_on:g} vs ε = 0 (Fig. 4)")
    else:
        path = figures.four_panel(res, run.true_hysteresis(), out,
                                  title=f"{law}, λ = {lam:g}, ε = {eps:g} ({args.params})")
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
