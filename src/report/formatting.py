"""How the report writes numbers: ours through `format_number` (one place, so the tests can check
the HTML against the metrics JSON), the thesis's as printed there (`quoted_number`)."""

from __future__ import annotations

NOT_AVAILABLE = "n/a"
NOT_GIVEN = "not given"
NOT_COMPARABLE = "—"


def format_number(value: float | int | None, digits: int = 4, signed: bool = False, scientific: bool = False) -> str:
    """`value` with `digits` decimals (a + on positives when `signed`; 1.23e-06 style when `scientific`);
    None (undefined) -> "n/a"."""
    if value is None:
        return NOT_AVAILABLE
    style = "e" if scientific else "f"
    text = f"{value:+.{digits}{style}}" if signed else f"{value:.{digits}{style}}"
    if float(text) == 0:   # no "-0.0000"
        text = text.replace("-", "+" if signed else "")
    return text


def quoted_number(value: float | None, printed: str | None = None) -> str:
    """A thesis number as the thesis prints it (`printed`; else no padding, no invented digits)."""
    if value is None:
        return NOT_GIVEN
    return printed or f"{value:g}"
