"""A sweep's jobs summarised over their seeds: one row per setting (the swept values other than
`seed`) with the mean and standard deviation of each metric over its seeds, and each setting
compared with the reference setting (`sweep.reference`, else the first).

Single runs on the embedded default are noisy (a SegNet's val mIoU can move by 0.1 from one epoch
to the next), so each setting's difference to the reference comes with the p of a t-test over the
seeds (src/statistics.py: paired where the two share their seeds, else Welch's), not adjusted for
the other settings; the report's verdicts adjust across all claims. The standard deviation is the
sample one (n - 1); with one seed there is no spread and no p. A failed job (error, or a metric that
is not finite) is counted in `failed` and left out of the statistics."""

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


def seed_values(rows: list, metric: str) -> dict[int, float]:
    """seed -> the finite value of `metric` in each finished job's row (the row's position where the
    sweep does not set seeds, so that nothing pairs)."""
    import pandas as pd

    values = {}
    for position, row in enumerate(rows):
        value = row[metric]
        if pd.notna(value) and math.isfinite(float(value)):
            values[int(row[SEED]) if SEED in row and pd.notna(row[SEED]) else -1 - position] = float(value)
    return values


def summarise(frame, swept: list[str], reference: dict[str, str] | None = None):
    """The results table (src.train.sweep.results_frame: one row per job) as one row per setting:
    the swept keys but `seed`, `seeds` (finished jobs) and `failed`, then per metric `<m>_mean`,
    `<m>_std`, and against the reference setting `<m>_difference` and `<m>_p` (two-sided, unadjusted)."""
    import pandas as pd

    from src.statistics import compare  # scipy: imported when a table is written, not at every job's start

    keys = [key for key in swept if key != SEED]
    settings: dict[tuple, list] = {}
    for _, row in frame.iterrows():
        settings.setdefault(tuple(row[key] for key in keys), []).append(row)
    records, values = [], []
    for setting, rows in settings.items():
        good = [row for row in rows if not (isinstance(row["error"], str) and row["error"])]
        record = {**dict(zip(keys, setting, strict=True)), "seeds": len(good), "failed": len(rows) - len(good)}
        per_seed = {metric: seed_values(good, metric) for metric in SWEEP_METRICS}
        for metric in SWEEP_METRICS:
            record[f"{metric}_mean"], record[f"{metric}_std"] = mean_and_std(list(per_seed[metric].values()))
        records.append(record)
        values.append(per_seed)
    wanted = reference or {}
    chosen = next((index for index, record in enumerate(records)
                   if all(key in record and same_value(record[key], value) for key, value in wanted.items())),
                  0 if records else None)
    for index, record in enumerate(records):
        record["reference"] = index == chosen
        for metric in SWEEP_METRICS:
            mean, base = record[f"{metric}_mean"], records[chosen][f"{metric}_mean"]
            compared = index != chosen and mean is not None and base is not None
            record[f"{metric}_difference"] = mean - base if compared else None
            record[f"{metric}_p"] = compare(values[index][metric], values[chosen][metric]).p if compared else None
    columns = [*keys, "seeds", "failed", "reference",
               *(f"{metric}_{part}" for metric in SWEEP_METRICS for part in ("mean", "std", "difference", "p"))]
    return pd.DataFrame.from_records(records, columns=columns)
