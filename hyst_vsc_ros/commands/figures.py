"""``hyst-vsc figures PARAMS.yaml --out PNG``: the paper's figures from an offline run.

* default: the four panels of Fig. 3 — (a) states, (b) v, (c) u, (d) the (v, u) plane
  with the TRUE characteristic and the points used by the controller;
* ``--fig4``: the Fig. 4 comparison of the same file with its boundary layer ε and
  with ε = 0 (pure switching).
"""

from __future__ import annotations

import sys

from ..argtypes import output_file
from ..offline import Run
from ._common import check_outputs, command_parser, load_run, params_parent

#: File types ``--out`` may name (what the figures are saved as, by suffix).
SUFFIXES = (".png", ".pdf", ".svg")


def main(argv: list[str] | None = None) -> int:
    """``hyst-vsc figures``; exit code 0, or 2 for bad input (nothing written)."""
    ap = command_parser("hyst-vsc figures", __doc__,
                       parents=[params_parent(force_help="overwrite an existing figure")])
    ap.add_argument("--out", type=output_file(*SUFFIXES), required=True,
                    help=f"figure to write ({', '.join(SUFFIXES)})")
    ap.add_argument("--fig4", action="store_true",
                    help="compare with and without boundary layer (Fig. 4)")
    args = ap.parse_args(argv)
    (out,) = check_outputs(ap, [args.out], args.force)
    run = load_run(ap, args)
    from ..plotting import figures

    print(f"simulating {args.params} offline ...", file=sys.stderr)
    lam = run.value("controller", "lambda")
    eps = run.value("controller", "epsilon")
    law = run.value("controller", "law")
    marks = figures.Marks(x_ref=float(run.value("controller", "x_ref")), lam=lam,
                          epsilon=eps, plant=str(run.value("plant", "plant.model")))
    if args.fig4:
        eps_on = eps if eps > 0 else 0.05
        with_bl = Run.from_file(args.params, {**run.overrides, "epsilon": eps_on})
        without = Run.from_file(args.params, {**run.overrides, "epsilon": 0.0})
        path = figures.compare_boundary_layer(
            with_bl.simulate(args.duration), without.simulate(args.duration),
            run.true_hysteresis(), out,
            title=f"{law}, λ = {lam:g}: ε = {eps_on:g} vs ε = 0 (Fig. 4)",
            labels=(f"ε = {eps_on:g} (boundary layer)", "ε = 0 (pure switching)"),
            marks=marks)
    else:
        path = figures.four_panel(run.simulate(args.duration), run.true_hysteresis(), out,
                                  title=f"{law}, λ = {lam:g}, ε = {eps:g} ({args.params})",
                                  marks=marks)
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
