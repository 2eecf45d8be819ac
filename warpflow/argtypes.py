"""argparse types shared by the command-line modules: each refuses a bad value in one line naming it and the rule."""

from __future__ import annotations

import argparse

__all__ = ["whole_number"]


def whole_number(minimum: int, what: str = "a whole number"):
    """argparse type: an integer >= ``minimum``; the error reads ``'TEXT': must be WHAT >= MINIMUM``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: must be {what} >= {minimum}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{text!r}: must be {what} >= {minimum}")
        return value

    return parse
