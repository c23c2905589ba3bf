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

from src.core.outputs import SWEEP_METRICS
from src.statistics import SEED, compare, mean_and_std, same_value, seed_values


def summarise(frame, swept: list[str], reference: dict[str, str] | None = None):
    """The results table (src.train.sweep.results_frame: one row per job) as one row per setting:
    the swept keys but `seed`, `seeds` (finished jobs) and `failed`, then per metric `<m>_mean`,
    `<m>_std`, and against the reference setting `<m>_difference` and `<m>_p` (two-sided, unadjusted)."""
    import pandas as pd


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
