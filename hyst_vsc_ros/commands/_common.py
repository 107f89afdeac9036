"""Small helpers shared by the subcommands (argument parsing of overrides, output paths)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..experiment import SPECS


def parse_set(items: list[str] | None) -> dict[str, Any]:
    """``["lambda=5", "law=lemma"]`` → typed overrides, checked against the parameter specs."""
    out: dict[str, Any] = {}
    for item in items or []:
        name, sep, text = item.partition("=")
        if not sep:
            raise argparse.ArgumentTypeError(f"--set expects NAME=VALUE, got {item!r}")
        if name not in SPECS:
            raise argparse.ArgumentTypeError(f"--set: unknown parameter {name!r}")
        value = yaml.safe_load(text)
        if SPECS[name].kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        out[name] = value
    return out


def add_set_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--set", action="append", metavar="NAME=VALUE",
                        help="override a parameter of every node (repeatable), "
                             "e.g. --set lambda=5 --set law=lemma")


def output_path(path: str | Path, force: bool) -> Path:
    """Refuse to overwrite an existing file or non-empty directory unless ``force``."""
    path = Path(path)
    if path.exists() and not force and (path.is_file() or any(path.iterdir())):
        raise FileExistsError(f"{path} exists; pass --force to overwrite it")
    return path


def fail(prog: str, err: Exception) -> int:
    print(f"{prog}: error: {err}", file=sys.stderr)
    return 2


def json_default(obj: Any) -> Any:
    """``json.dumps(default=...)`` for numpy scalars and arrays (anything else: str)."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return str(obj)
