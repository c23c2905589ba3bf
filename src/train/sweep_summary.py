"""A sweep's jobs summarised over their seeds: one row per setting (the swept values other than
`seed`) with the mean and standard deviation of each metric over its seeds, and each setting
compared with the reference setting (`sweep.reference`, else the first).

Single runs on the embedded default are noisy (a SegNet's val mIoU can move by 0.1 from one epoch
to the next), so a difference is only a claim when it exceeds the seed spread: here, when the two
settings' mean +- std intervals do not overlap (|mean - reference mean| > std + reference std).
The standard deviation is the sample one (n - 1); with one seed there is no spread and no claim.
A failed job (error, or a metric that is not finite) is counted in `failed` and left out of the
statistics."""

from __future__ import annotations

import math

from src.outputs import SWEEP_METRICS

SEED = "seed"


def same_value(value: object, wanted: object) -> bool:
    """An override value equal to a reference value, as numbers where both are (1e-3 == 0.001)."""
    try:
        return math.isclose(float(value), float(wanted), rel_tol=1e-12)
    except (TypeError, ValueError):
        return str(value).lower() == str(wanted).lower()


def mean_and_std(values: list[float]) -> tuple[float | None, float | None]:
    """The mean and the sample standard deviation (n - 1); no std for one value, nothing for none."""
    if not values:
        return None, None
    mean = sum(values) / len(values)
    if len(values) < 2:
        return mean, None
    return mean, math.sqrt(sum((value - mean) ** 2 for value in values) / (len(values) - 1))


def exceeds_spread(difference: float | None, std: float | None, reference_std: float | None) -> bool | None:
    """Whether |difference| is larger than the two settings' seed spreads together; None without a spread."""
    if difference is None or std is None or reference_std is None:
        return None
    return abs(difference) > std + reference_std


def summarise(frame, swept: list[str], reference: dict[str, str] | None = None):
    """The results table (src.train.sweep.results_frame: one row per job) as one row per setting:
    the swept keys but `seed`, `seeds` (finished jobs) and `failed`, then per metric `<m>_mean`,
    `<m>_std`, and against the reference setting `<m>_difference` and `<m>_exceeds_spread`."""
    import pandas as pd

    keys = [key for key in swept if key != SEED]
    settings: dict[tuple, list] = {}
    for _, row in frame.iterrows():
        settings.setdefault(tuple(row[key] for key in keys), []).append(row)
    records = []
    for setting, rows in settings.items():
        good = [row for row in rows if not (isinstance(row["error"], str) and row["error"])]
        record = {**dict(zip(keys, setting, strict=True)), "seeds": len(good), "failed": len(rows) - len(good)}
        for metric in SWEEP_METRICS:
            values = [float(row[metric]) for row in good if pd.notna(row[metric]) and math.isfinite(float(row[metric]))]
            record[f"{metric}_mean"], record[f"{metric}_std"] = mean_and_std(values)
        records.append(record)
    wanted = reference or {}
    chosen = next((record for record in records
                   if all(key in record and same_value(record[key], value) for key, value in wanted.items())),
                  records[0] if records else None)
    for record in records:
        record["reference"] = record is chosen
        for metric in SWEEP_METRICS:
            mean, base = record[f"{metric}_mean"], chosen[f"{metric}_mean"]
            difference = None if record is chosen or mean is None or base is None else mean - base
            record[f"{metric}_difference"] = difference
            record[f"{metric}_exceeds_spread"] = exceeds_spread(difference, record[f"{metric}_std"],
                                                                chosen[f"{metric}_std"])
    columns = [*keys, "seeds", "failed", "reference",
               *(f"{metric}_{part}" for metric in SWEEP_METRICS for part in ("mean", "std", "difference",
                                                                               "exceeds_spread"))]
    return pd.DataFrame.from_records(records, columns=columns)
