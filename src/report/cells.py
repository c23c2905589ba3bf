"""The cells and tables the report is made of: labels, the thesis's values as printed, our numbers
with the file and key they came from, and ours − thesis only where the two are comparable."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

from src.report.formatting import NOT_COMPARABLE, format_number, quoted_number
from src.report.inputs import ReportInputs
from src.report.thesis import ThesisValue


@dataclass(frozen=True)
class Cell:
    """One table cell. role: label | thesis | ours | difference | derived | quoted."""

    text: str
    role: str = "label"
    source: str = ""            # "<file>#<dotted key>" of an "ours" number
    value: float | None = None  # the number before formatting
    digits: int | None = None
    scientific: bool = False
    note: str = ""
    href: str = ""


@dataclass(frozen=True)
class Table:
    key: str
    title: str
    reference: str              # the thesis's table / figure / section
    source: str                 # the stage and file our numbers come from
    columns: tuple[str, ...]
    rows: list[list[Cell]]
    notes: list[str] = field(default_factory=list)


def label(text: object, note: str = "") -> Cell:
    return Cell(str(text), note=note)


def thesis_cell(quoted: ThesisValue, role: str = "thesis") -> Cell:
    """A thesis value as printed there; role "quoted" for prior work that nothing here reruns."""
    return Cell(quoted_number(quoted.value, quoted.printed), role, value=quoted.value, note=quoted.reference)


def at(data: dict | list, dotted: str) -> object:
    """data["a"][0]["b"] for "a.0.b": a value of a file src.report.inputs has already checked."""
    return functools.reduce(lambda node, key: node[int(key)] if isinstance(node, list) else node[key],
                            dotted.split("."), data)


def ours(data: dict, file: str, dotted: str, digits: int = 4, note_if_null: str = "", scientific: bool = False) -> Cell:
    """Our number at `dotted` in `file` (already checked by src.report.inputs); null -> "n/a"."""
    value = at(data, dotted)
    value = None if value is None else float(value)
    return Cell(format_number(value, digits, scientific=scientific), "ours", f"{file}#{dotted}", value, digits,
                scientific, note_if_null if value is None else "")


def derived(value: float | None, digits: int, note: str) -> Cell:
    """A number computed here from others (a ratio, a sum); `note` says from what."""
    return Cell(format_number(value, digits), "derived", value=value, digits=digits, note=note)


SYNTHETIC_DIFFERENCE = "not comparable: ours on the embedded synthetic data, the thesis's on the real datasets"


def on_real_data(inputs: ReportInputs) -> bool:
    """Whether our numbers come from the real datasets (data.source = real), so that subtracting the
    thesis's means something."""
    return inputs.params.data.source == "real"


def comparability_notes(inputs: ReportInputs) -> list[str]:
    if on_real_data(inputs):
        return []
    return ["ours − thesis is left out (—): our numbers are from the embedded synthetic data, the thesis's from "
            "the real datasets, so their difference measures the data, not the method. With data=real it is shown."]


def difference(our_value: float | None, thesis_value: float | None, real_data: bool, digits: int = 4) -> Cell:
    """ours − thesis; "—" where either is missing, or where ours are not from the real data."""
    if our_value is None or thesis_value is None:
        return Cell(NOT_COMPARABLE, "difference")
    if not real_data:
        return Cell(NOT_COMPARABLE, "difference", note=SYNTHETIC_DIFFERENCE)
    value = our_value - thesis_value
    return Cell(format_number(value, digits, signed=True), "difference", value=value, digits=digits)


def not_measured(note: str = "") -> Cell:
    return Cell(NOT_COMPARABLE, "ours", note=note)
