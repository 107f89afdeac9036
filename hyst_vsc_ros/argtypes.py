"""argparse ``type=`` converters shared by the command-line tools.

Each converter either returns the value or raises :class:`argparse.ArgumentTypeError`
with the rule it checks, which argparse prints as one line
(``PROG: error: argument --duration: must be a finite number > 0, got -1``) with exit
code 2.  Nothing here touches the file system beyond reading an input file.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn

__all__ = ["CommandParser", "finite_float", "input_file", "int_in", "non_negative_float",
           "non_negative_int", "output_dir", "output_file", "params_file", "positive_float",
           "positive_int", "worker_count"]


class CommandParser(argparse.ArgumentParser):
    """An :class:`argparse.ArgumentParser` whose errors are one line
    (``PROG: error: REASON (see PROG -h)``) with exit code 2, without the usage block."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} -h)\n")


def _number(text: str, kind: type) -> float | int:
    try:
        return kind(text)
    except ValueError:
        what = "an integer" if kind is int else "a number"
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None


def positive_int(text: str) -> int:
    """An integer > 0."""
    value = int(_number(text, int))
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be an integer > 0, got {text}")
    return value


def int_in(lo: int, hi: int, what: str = "") -> Callable[[str], int]:
    """A converter for an integer in [lo, hi] (``what``: its unit, for the message)."""
    def convert(text: str) -> int:
        value = int(_number(text, int))
        if not lo <= value <= hi:
            unit = f" {what}" if what else ""
            raise argparse.ArgumentTypeError(
                f"must be an integer in [{lo:,}, {hi:,}]{unit}, got {text}")
        return value

    convert.__name__ = f"integer in [{lo}, {hi}]"
    return convert


#: Local worker processes a command may start.
MAX_WORKERS = 256


def worker_count(text: str) -> int:
    """A number of local processes: an integer in [1, :data:`MAX_WORKERS`]."""
    value = positive_int(text)
    if value > MAX_WORKERS:
        raise argparse.ArgumentTypeError(f"must be <= {MAX_WORKERS} local processes, "
                                         f"got {text}")
    return value


def non_negative_int(text: str) -> int:
    """An integer >= 0."""
    value = int(_number(text, int))
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text}")
    return value


def finite_float(text: str) -> float:
    """Any finite number (no nan, no inf)."""
    value = float(_number(text, float))
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0."""
    value = float(_number(text, float))
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def non_negative_float(text: str) -> float:
    """A finite number >= 0."""
    value = float(_number(text, float))
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text}")
    return value


def input_file(text: str) -> str:
    """An existing regular file (not a directory)."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a directory, expected a file")
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"{text}: no such file")
    return text


def params_file(text: str) -> str:
    """An existing, readable UTF-8 text file (a ROS 2 parameter file; its content is
    checked by :func:`hyst_vsc_ros.io.yaml_config.load_params_file`)."""
    input_file(text)
    from .io.yaml_config import MAX_FILE_BYTES

    try:
        size = Path(text).stat().st_size
        if size > MAX_FILE_BYTES:
            raise argparse.ArgumentTypeError(
                f"{text}: {size:,} bytes; a parameter file may have at most "
                f"{MAX_FILE_BYTES:,}")
        Path(text).read_bytes().decode("utf-8")
    except OSError as err:
        raise argparse.ArgumentTypeError(f"{text}: cannot be read ({err.strerror})") from None
    except UnicodeDecodeError:
        raise argparse.ArgumentTypeError(
            f"{text}: not a text file (not UTF-8), expected a ROS 2 parameter file") from None
    return text


def output_file(*suffixes: str) -> Callable[[str], str]:
    """A converter for a file to write whose name ends in one of ``suffixes``
    (e.g. ``".png"``), and that is not an existing directory.  Whether an existing
    file may be replaced is decided later (``--force``)."""
    allowed = tuple(s.lower() for s in suffixes)

    def convert(text: str) -> str:
        path = Path(text)
        if allowed and path.suffix.lower() not in allowed:
            raise argparse.ArgumentTypeError(
                f"must name a {' or '.join(allowed)} file, got {text}")
        if path.is_dir():
            raise argparse.ArgumentTypeError(f"{text} is a directory, expected a file")
        return text

    convert.__name__ = f"{'/'.join(allowed) or 'output'} file"
    return convert


def output_dir(text: str) -> str:
    """A directory to write into: new, or an existing directory (not a file)."""
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a file, expected a directory")
    return text
