"""Image sizes on the command line: "192x384" -> (192, 384), height then width. Any size is at most
MAX_NETWORK_SIDE a side (SegNet's first activations at 2048x2048 take 1 GiB); a network input is
at least MIN_NETWORK_SIDE (SegNet pools five times by 2: a smaller side leaves no pixel)."""

from __future__ import annotations

import argparse

MIN_NETWORK_SIDE = 32
MAX_NETWORK_SIDE = 2048
ROBOT_INPUT = (192, 384)     # the robot's network input, the bottom crop of its camera frame (Sec. V-B)


def size_text(size: tuple[int, int]) -> str:
    """(192, 384) -> "192x384", as parse_size reads it and the timing records name it."""
    return f"{size[0]}x{size[1]}"


def parse_size(text: str, low: int = 1) -> tuple[int, int]:
    """(height, width) of "HEIGHTxWIDTH"; an argparse.ArgumentTypeError (argparse prints its message)
    for anything else or a side outside low..MAX_NETWORK_SIDE."""
    try:
        height, width = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must be HEIGHTxWIDTH, e.g. 192x384, got {text!r}") from None
    if not (low <= height <= MAX_NETWORK_SIDE and low <= width <= MAX_NETWORK_SIDE):
        raise argparse.ArgumentTypeError(f"each side must be within {low}..{MAX_NETWORK_SIDE} pixels, got {text!r}")
    return height, width


def network_size(text: str) -> tuple[int, int]:
    """A network input size: parse_size with sides of at least MIN_NETWORK_SIDE."""
    return parse_size(text, MIN_NETWORK_SIDE)
