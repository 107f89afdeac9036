"""What the subcommands share: the one-line error parser, the arguments of a parameter
file (one argparse parent), overrides, output paths, JSON of numpy values, the
``identified.yaml`` of the identification commands.

Bad input is reported as ``PROG: error: REASON`` on one line with exit code 2, before
anything is written (:func:`command_parser`, :func:`load_run`, :func:`check_outputs`).
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import sys
import tempfile
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
import yaml

from .. import experiment
from ..argtypes import (
    CommandParser,
    output_dir,
    params_file,
    positive_float,
    positive_int,
    worker_count,
)
from ..experiment import SPECS, ConfigError
from ..io.claims import claim_output, release_outputs
from ..io.yaml_config import (
    WILDCARD,
    ParamsFileError,
    dump_params_file,
    load_params_file,
    node_params,
)
from ..params_spec import closest
from ..topics import NODES

if TYPE_CHECKING:
    from ..offline import Run

__all__ = ["BAD_INPUT", "add_set_argument", "add_study_arguments", "check_outputs", "claim_output",
           "command_parser", "fail", "finish_study", "identified_sections", "json_text",
           "load_base", "load_run", "load_study", "output_path", "param_table", "params_parent",
           "parse_set", "probe_writable", "record_title", "report_identified", "truth_summary",
           "write_identified"]

_T = TypeVar("_T")

#: Exceptions that mean "the input is wrong" (reported in one line, exit code 2).
BAD_INPUT: tuple[type[Exception], ...] = (ConfigError, ValueError, FileExistsError,
                                          argparse.ArgumentTypeError, OSError)


def command_parser(prog: str, doc: str | None, **kwargs: Any) -> CommandParser:
    """The parser of a subcommand: one-line errors, ``doc`` as the description.  A
    command starts here, so the outputs an earlier command of this process claimed are
    given back (:mod:`~hyst_vsc_ros.io.claims`; ``hyst-vsc`` does it as a command ends)."""
    release_outputs()
    return CommandParser(prog=prog, description=doc,
                         formatter_class=argparse.RawDescriptionHelpFormatter, **kwargs)


def parse_set(items: list[str] | None) -> dict[str, Any]:
    """``["lambda=5", "law=lemma"]`` → typed overrides, checked against the parameter specs."""
    out: dict[str, Any] = {}
    for item in items or []:
        name, sep, text = item.partition("=")
        if not sep:
            raise argparse.ArgumentTypeError(f"--set expects NAME=VALUE, got {item!r}")
        if name not in SPECS:
            near = closest(name, SPECS)
            hint = ("; did you mean " + " or ".join(repr(m) for m in near) + "?"
                    if near else " (docs/parameters.md lists them)")
            raise argparse.ArgumentTypeError(f"--set: unknown parameter {name!r}{hint}")
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError:
            raise argparse.ArgumentTypeError(f"--set {name}: not a value: {text!r}") from None
        if SPECS[name].kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        out[name] = value
    return out


def add_set_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--set", action="append", metavar="NAME=VALUE",
                        help="override a parameter of every node (repeatable), "
                             "e.g. --set lambda=5 --set law=lemma")


def params_parent(*, force_help: str = "overwrite existing outputs",
                  duration_help: str = "seconds (default: experiment.duration of the file)"
                  ) -> argparse.ArgumentParser:
    """The arguments of every command that runs a parameter file: ``params``,
    ``--duration``, ``--force`` and ``--set`` (use as ``parents=[params_parent()]``)."""
    parent = argparse.ArgumentParser(add_help=False)
    parent.add_argument("params", type=params_file,
                        help="ROS 2 parameter file, e.g. config/fig3.yaml")
    parent.add_argument("--duration", type=positive_float, default=None, help=duration_help)
    parent.add_argument("--force", action="store_true", help=force_help)
    add_set_argument(parent)
    return parent


def load_run(ap: argparse.ArgumentParser, args: argparse.Namespace) -> Run:
    """The :class:`~hyst_vsc_ros.offline.Run` of ``args.params`` with ``args.set``;
    bad input ends the command through ``ap.error`` (one line, exit 2)."""
    from ..offline import Run

    try:
        overrides = parse_set(args.set)
    except argparse.ArgumentTypeError as err:
        ap.error(str(err))
    if getattr(args, "duration", None) is not None:  # the run's duration, as logged
        overrides["experiment.duration"] = float(args.duration)
    try:
        run = Run.from_file(args.params, overrides)
        duration = run.value("plant", "experiment.duration")
        if (isinstance(duration, bool) or not isinstance(duration, (int, float))
                or not math.isfinite(duration) or duration <= 0):
            raise ConfigError(f"experiment.duration must be a finite number > 0, "
                              f"got {duration!r}")
    except BAD_INPUT as err:
        message = " ".join(str(err).split())  # e.g. a YAML error's own line breaks
        if args.params not in message:
            where = args.params + (f" with --set {' '.join(args.set)}" if args.set else "")
            message = f"{where}: {message}"
        ap.error(message)
    from .limits import SINGLE_BYTES_PER_STEP, check_memory, check_period, steps

    n = steps(run.duration, 1.0 / run.control_period)
    try:
        check_period(run.duration, run.control_period,
                     "--duration" if args.duration is not None else "experiment.duration")
        check_memory(f"a run of {run.duration:g} s ({n:,} control steps)",
                     n * SINGLE_BYTES_PER_STEP, "shorten --duration / experiment.duration")
    except ValueError as err:
        ap.error(str(err))
    return run


def add_study_arguments(parser: argparse.ArgumentParser, name: str) -> None:
    """What every study (certify, design-map) takes besides its own: ``--duration`` per
    run, where the batches go (``--chunk``, ``--workers``, ``--scheduler``), ``--out`` for
    ``<name>.json`` and ``.png``, ``--force`` and ``--set``."""
    parser.add_argument("--duration", type=positive_float, default=3.0,
                        help="seconds per run (3)")
    parser.add_argument("--chunk", type=positive_int, default=256,
                        help="runs per batch, one task each (256)")
    parser.add_argument("--workers", type=worker_count, default=1,
                        help="local processes for the tasks (1: this process)")
    parser.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                        help="run the tasks on this Dask scheduler (see "
                             "docs/batch-and-dask.md)")
    parser.add_argument("--out", type=output_dir, default=None,
                        help=f"directory for {name}.json and .png")
    parser.add_argument("--force", action="store_true", help="overwrite existing outputs")
    add_set_argument(parser)


def load_study(args: argparse.Namespace) -> tuple[Run, Path | None, Any]:
    """The run of a study's ``params`` with ``--set``, its checked ``--out`` (None if not
    given) and the mapper of ``--scheduler`` / ``--workers`` (None: the tasks run here);
    a bad duration or file, an output that exists or a ``--scheduler`` that cannot be
    reached raises (before anything is written)."""
    from ..offline import Run
    from .limits import check_duration, check_period

    check_duration(args.duration)
    run = Run.from_file(args.params, parse_set(args.set))
    check_period(args.duration, run.control_period)
    out = output_path(args.out, args.force) if args.out else None
    if not (args.scheduler or args.workers > 1):
        return run, out, None
    from ..distributed import ChunkMapper, check_scheduler

    if args.scheduler:
        check_scheduler(args.scheduler)
    return run, out, ChunkMapper(args.scheduler, args.workers)


def probe_writable(path: str | Path) -> None:
    """Raise :class:`OSError` (naming ``path``) if ``path`` could not be written: a file
    cannot be created in it (an existing directory) or beside it (its nearest existing
    ancestor).  Tried with a temporary file that is removed at once: nothing stays."""
    path = Path(path)
    where = path if path.is_dir() else path.parent
    where = Path(os.path.abspath(where))
    while not where.exists():
        where = where.parent
    if not where.is_dir():
        raise NotADirectoryError(f"{path}: cannot be created, {where} is a file")
    try:
        fd, name = tempfile.mkstemp(prefix=".hyst-vsc-probe-", dir=where)
    except OSError as err:
        raise PermissionError(f"{path}: cannot write there ({where}: "
                              f"{err.strerror or err})") from None
    os.close(fd)
    os.unlink(name)


def output_path(path: str | Path, force: bool) -> Path:
    """Refuse to overwrite an existing file or non-empty directory unless ``force``, a
    path that cannot be written (:func:`probe_writable`) and one that another command is
    writing now (:func:`claim_output`), before any work is done."""
    path = Path(path)
    if path.exists() and not force and (path.is_file() or any(path.iterdir())):
        raise FileExistsError(f"{path} exists; pass --force to overwrite it")
    probe_writable(path)
    claim_output(path)
    return path


def check_outputs(ap: argparse.ArgumentParser, paths: Iterable[str | Path],
                  force: bool) -> list[Path]:
    """:func:`output_path` of each path; an existing or unwritable one ends the command
    (exit 2)."""
    try:
        return [output_path(p, force) for p in paths]
    except OSError as err:  # FileExistsError, PermissionError, NotADirectoryError
        ap.error(str(err))


def fail(prog: str, err: Exception) -> int:
    print(f"{prog}: error: {err}", file=sys.stderr)
    return 2


def _finite_or_none(obj: Any) -> Any:
    """``obj`` with numpy scalars and arrays as Python values and every non-finite float
    (NaN, ±inf) replaced by None, recursively."""
    if isinstance(obj, np.ndarray | np.generic):
        obj = obj.tolist() if isinstance(obj, np.ndarray) else obj.item()
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite_or_none(v) for v in obj]
    return obj


def json_text(data: Any) -> str:
    """Strict JSON (RFC 8259) of a command's result: a non-finite number (a metric a run
    did not reach, an unbounded interval) is written as ``null``, never as the
    ``NaN``/``Infinity`` that strict parsers (jq, JavaScript, serde) refuse."""
    return json.dumps(_finite_or_none(data), indent=1, default=str, allow_nan=False)


def finish_study(out: Path | None, name: str, study: Any, args: argparse.Namespace, run: Run,
                 figure: str, title: str, engine: str = "") -> None:
    """The study's wall-time line on stderr and, with ``--out``, its ``<name>.json`` (its
    ``as_dict()`` with the parameter file and the overrides) and ``<name>.png``
    (``figure``: ``module.function`` of :mod:`hyst_vsc_ros.plotting`, imported only then,
    called as ``function(study, path, title=title)``)."""
    where = args.scheduler or f"{args.workers} local process(es)"
    print(f"wall time {study.wall_time:.1f} s ({engine + ', ' if engine else ''}{where})",
          file=sys.stderr)
    if out is None:
        return
    import importlib

    module, function = figure.rsplit(".", 1)
    draw = getattr(importlib.import_module(f"..plotting.{module}", __package__), function)
    out.mkdir(parents=True, exist_ok=True)
    data = study.as_dict()
    data.update({"params_file": str(args.params), "overrides": run.overrides})
    (out / f"{name}.json").write_text(json_text(data))
    png = draw(study, out / f"{name}.png", title=title)
    print(f"wrote {out / f'{name}.json'} and {png}", file=sys.stderr)


# ---------------------------------------------------------------- identified.yaml
def load_base(ap: argparse.ArgumentParser, path: str,
              derive: Callable[[dict[str, dict[str, Any]]], _T]
              ) -> tuple[dict[str, dict[str, Any]], _T]:
    """The sections of the ``--base`` file ``path`` and ``derive(sections)``; a file that
    cannot be read or derived from ends the command (one line, exit 2)."""
    try:
        base = load_params_file(path)
        return base, derive(base)
    except (ParamsFileError, ConfigError) as err:
        ap.error(" ".join(str(err).split()))


def identified_sections(ap: argparse.ArgumentParser, args: argparse.Namespace,
                        base: dict[str, dict[str, Any]], values: dict[str, float]
                        ) -> dict[str, dict[str, Any]]:
    """The base file's sections with ``values`` set (in ``/**`` and wherever a section has
    them), checked as every node checks its parameters; values that do not make a valid
    file end the command (exit 2, naming ``args.input`` and ``args.base``)."""
    out = copy.deepcopy(base)
    if WILDCARD not in out:
        out = {WILDCARD: {}, **out}
    for name, flat in out.items():
        for key, value in values.items():
            if name == WILDCARD or key in flat:
                flat[key] = float(value)
    try:
        for node in NODES:
            experiment.check(node_params(out, node), node)
    except ConfigError as err:
        ap.error(f"{args.input}: the identified parameters do not make a valid file with "
                 f"{args.base}: {err}")
    return out


def truth_summary(truth: dict[str, float], estimate: dict[str, float], fit: dict[str, float],
                  inside: bool | None) -> dict[str, Any]:
    """The ``truth`` of an identification's JSON: the TRUE values a log holds, the
    relative errors of the estimate and of the fit, whether the box holds them."""
    def rel(values: dict[str, float]) -> dict[str, float]:
        return {k: abs(values[k] - x) / max(abs(x), 1e-12) for k, x in truth.items()}

    return {"params": truth, "relative_error": rel(estimate), "relative_error_fit": rel(fit),
            "inside_box": inside}


def param_table(what: str, estimate: Mapping[str, float],
                box: Mapping[str, tuple[float, float]] | None, width: int = 6,
                prior: Mapping[str, float] | None = None) -> list[str]:
    """The lines of an identification's table: each parameter's ``what`` (estimate or
    centre) and, with a box, its bounds and half width (and the ``prior`` rho)."""
    head = f"{'param':<{width}} {what:>12} "
    if box:
        head += f"{'box low':>12} {'box high':>12} {'half width':>11}"
        head += f" {'prior rho':>10}" if prior is not None else ""
    rows = [head]
    for k, value in estimate.items():
        line = f"{k:<{width}} {value:12.6g} "
        if box:
            lo, hi = box[k]
            line += f"{lo:12.6g} {hi:12.6g} {0.5 * (hi - lo):11.3g}"
            line += f" {prior[k]:10.3g}" if prior is not None else ""
        rows.append(line)
    return rows


def write_identified(out: Path, prog: str, args: argparse.Namespace,
                     sections: dict[str, dict[str, Any]], record: str, values: str,
                     json_name: str, data: dict[str, Any]) -> None:
    """``out/identified.yaml``: ``sections`` under a comment naming ``prog``, the input
    (``record``: what it held) and base files and what the ``values`` are; and
    ``out/<json_name>``: ``data``."""
    out.mkdir(parents=True, exist_ok=True)
    head = (f"# Identified by {prog} from {Path(args.input).name} ({record}); {values}.\n"
            f"# Everything else copied from {Path(args.base).name}.\n")
    (out / "identified.yaml").write_text(head + dump_params_file(sections))
    (out / json_name).write_text(json_text(data) + "\n")


def record_title(record: Any, title: str) -> str:
    """The plot title of an identification from ``record``: a recovered log says so."""
    return f"RECOVERED (truncated) log - {title}" if record.warnings else title


def report_identified(prog: str, out: Path, files: list[str], seconds: float,
                      banner: str, no_box: str, warnings: Iterable[str] = ()) -> int:
    """The last lines of an identification command: ``no_box`` (a note, '' if a box was
    computed), the record's ``warnings`` and the banner as warnings, what was written;
    its exit code (1 with a banner: written, but not to be trusted)."""
    if no_box:
        print(f"note: {no_box}", file=sys.stderr)
    for line in warnings:
        print(f"{prog}: warning: {line}", file=sys.stderr)
    if banner:
        print(f"{prog}: warning: {banner}", file=sys.stderr)
    print(f"wrote {out}/{', '.join(files)} ({seconds:.2f} s)")
    return 1 if banner else 0
