"""Argument types for the command lines: each refuses a bad value with a message that
names what is allowed (argparse prints it with the option and exits 2)."""

from __future__ import annotations

import argparse
import math


def _number(text: str, kind=float):
    try:
        v = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
    if kind is float and not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text!r}: give a finite number")
    return v


def positive_int(text: str) -> int:
    """An integer >= 1 (processes, counts)."""
    v = _number(text, int)
    if v < 1:
        raise argparse.ArgumentTypeError(f"{v}: must be an integer >= 1")
    return v


def workers(text: str) -> int:
    """Worker processes: 1 .. 1024."""
    v = positive_int(text)
    if v > 1024:
        raise argparse.ArgumentTypeError(f"{v}: at most 1024 worker processes")
    return v


def seed(text: str) -> int:
    """A random seed: an integer 0 .. 2^32 - 1."""
    v = _number(text, int)
    if not 0 <= v < 2**32:
        raise argparse.ArgumentTypeError(f"{v}: a seed is an integer from 0 to 2^32 - 1")
    return v


def finite_float(text: str) -> float:
    return _number(text)


def positive_float(text: str) -> float:
    v = _number(text)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"{v:g}: must be > 0")
    return v


def unit_interval(text: str) -> float:
    """A shape index in [0, 1]."""
    v = _number(text)
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"{v:g}: a shape index is between 0 and 1")
    return v


def add_executor_options(parser: argparse.ArgumentParser, what: str) -> None:
    """``--workers``, ``--executor`` and ``--scheduler`` for a command that runs batches."""
    parser.add_argument("--workers", type=workers, default=None,
                        help=f"worker processes for {what} (default: one per core)")
    parser.add_argument("--executor", metavar="NAME", default=None,
                        help="where the runs go: serial, processes (the default), dask, or an "
                             "installed executor plugin (demrun --list-plugins)")
    parser.add_argument("--scheduler", metavar="ADDRESS", default=None,
                        help="with --executor dask: 'local' (a LocalCluster here, the "
                             "default), tcp://HOST:PORT, or a scheduler file (.json)")


def executor_choice(args, block=None) -> tuple[str | None, int | None, str | None]:
    """(name, workers, scheduler) from the command line, else from a file's ``executor``
    block (``block``: an object with type, workers, scheduler), else the defaults."""
    name = args.executor or (block.type if block is not None else None)
    n = args.workers if args.workers is not None else (block.workers if block is not None else None)
    sched = args.scheduler or (block.scheduler if block is not None else None)
    if sched is not None and name is None:
        name = "dask"
    return name, n, sched


class Formatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions kept as written; each option's default shown after its help, unless
    it has none worth showing (a flag, or no default)."""

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if ("%(default)" not in text and default not in (None, False, argparse.SUPPRESS)
                and default != [] and action.option_strings):
            text += " (default: %(default)s)"
        return text
