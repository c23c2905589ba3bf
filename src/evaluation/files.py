"""Deterministic output bytes for the evaluate stage: rounded JSON payloads (NaN -> null) and an
.npz whose bytes depend on the arrays only (entries sorted, a fixed date, no pickled objects),
independent of how a numpy version's savez names, orders or dates its entries."""

from __future__ import annotations

import io
import math
import zipfile

import numpy as np

DECIMALS = 6
_EPOCH = (1980, 1, 1, 0, 0, 0)       # the earliest date a zip entry can carry


def rounded(value: object, decimals: int = DECIMALS) -> object:
    """A JSON-ready copy: floats (numpy's too) rounded, NaN / infinity -> None (null: undefined),
    numpy integers -> int, tuples -> lists; dict keys kept."""
    if isinstance(value, dict):
        return {str(key): rounded(item, decimals) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [rounded(item, decimals) for item in value]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        value = float(value)
        return round(value, decimals) + 0.0 if math.isfinite(value) else None   # + 0.0: no "-0.0"
    return value


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """The arrays as a compressed .npz (np.load reads it, allow_pickle=False), entries in sorted
    name order with a fixed date, so equal arrays give equal bytes."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name in sorted(arrays):
            array = np.asarray(arrays[name])
            if array.dtype.hasobject:
                raise ValueError(f"array '{name}' holds Python objects; an .npz here stores plain arrays only")
            entry = io.BytesIO()
            np.lib.format.write_array(entry, array, allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_EPOCH)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            archive.writestr(info, entry.getvalue())
    return buffer.getvalue()
