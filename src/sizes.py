"""Image sizes on the command line: "192x384" -> (192, 384), height then width."""

from __future__ import annotations

import argparse


def parse_size(text: str) -> tuple[int, int]:
    """(height, width) of "HEIGHTxWIDTH"; an argparse.ArgumentTypeError (argparse prints its message)
    for anything else or a size that is not positive."""
    try:
        height, width = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must be HEIGHTxWIDTH, e.g. 192x384, got {text!r}") from None
    if height < 1 or width < 1:
        raise argparse.ArgumentTypeError(f"size must be positive, got {text!r}")
    return height, width
