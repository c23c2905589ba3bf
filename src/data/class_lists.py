"""The public class lists that ship with the project (src/data/resources): the 150 SceneParsing
names of ADE20K's objectInfo150.txt and the OpenSurfaces substances, in release id order. The
synthesizer writes them into its files; the default label tables are built from them."""

from __future__ import annotations

from functools import cache
from importlib import resources


@cache
def _lines(filename: str) -> tuple[str, ...]:
    text = resources.files("src.data").joinpath(f"resources/{filename}").read_text(encoding="utf-8")
    return tuple(text.splitlines())


def ade20k_150_names() -> tuple[str, ...]:
    """SceneParsing class names; index 1 first."""
    return _lines("ade20k_150_names.txt")


def opensurfaces_substances() -> tuple[str, ...]:
    """OpenSurfaces substance names; release id 1 first (ids follow name order)."""
    return _lines("opensurfaces_substances.txt")
