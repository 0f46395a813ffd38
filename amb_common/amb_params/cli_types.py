"""argparse value types shared by the bench's commands (amb-bench, amb-campaign, amb-calibrate).

A refused value names itself and the accepted range in one line; argparse puts the option's name
before it and exits 2 before any work:

    ap.add_argument("--workers", type=integer(1))                 # '0' is refused: accepted an integer in [1, inf)
    ap.add_argument("--timeout", type=real(0.0, unit="wall seconds"))   # 'nan' ... a number of wall seconds in (0, inf)

Numbers must be finite: ``inf`` and ``nan`` are refused whatever the range.
"""
from __future__ import annotations

import argparse
import math


def integer(low: int, high: int | None = None):
    """An integer in [low, high] (high None: no upper bound)."""
    accepted = f"an integer in [{low}, {'inf)' if high is None else f'{high}]'}"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < low or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"{text!r} is refused: accepted {accepted}")
        return value
    return parse


def real(low: float, *, closed: bool = False, unit: str = ""):
    """A finite number above ``low`` (``closed``: at least ``low``)."""
    what = f"a number of {unit}" if unit else "a number"
    accepted = f"{what} in {'[' if closed else '('}{low:g}, inf)"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and (value >= low if closed else value > low)):
            raise argparse.ArgumentTypeError(f"{text!r} is refused: accepted {accepted}")
        return value
    return parse


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser whose refusal is one line on stderr, ``PROG: message``, exit 2 (argparse's
    usage block is left out: ``-h`` shows it). Sub-commands' parsers are of the same class."""

    def error(self, message):
        self.exit(2, f"{self.prog}: {message}\n")
