"""Per-epoch training curves as TSV (what `dvc plots` and the report read, Fig. B.4 / B.6)."""

from __future__ import annotations

import csv
import io


def history_tsv(history: list[dict]) -> str:
    """One row per epoch, columns in the order of the first record; floats with 6 significant digits."""
    if not history:
        raise ValueError("empty history: no epoch was trained")
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(history[0]), delimiter="\t", lineterminator="\n")
    writer.writeheader()
    for row in history:
        writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    return buffer.getvalue()
