"""The study's experiments in the report (conf/experiment/, python -m src.sweep +experiment=<name>):
each sweep table that has a summary over its seeds, under its thesis figure, with every setting's mean
± std and its difference to the study's setting; and the study's conclusions (thesis.CLAIMS) tested on
them: supported or contradicted only where the difference exceeds the seed spread (the two mean ± std
intervals do not overlap, src/train/sweep_summary.py), otherwise not decided."""

from __future__ import annotations

import math

from src.report import thesis
from src.report.cells import Cell, Table, label, thesis_cell
from src.report.formatting import NOT_COMPARABLE, format_number
from src.report.inputs import ReportInputs, Sweep
from src.train.sweep_summary import SEED, same_value

SHOWN_METRICS = (("val_mean_iou", "mean IoU"), ("val_class_average_accuracy", "class-average accuracy"),
                 ("val_rmse", "RMSE (cm)"), ("val_rmsle", "RMSLE"),
                 ("val_range_ratio", "range ratio (99th percentile predicted / true)"))
COMMAND = "python -m src.sweep +experiment={}"


def number(value: object) -> float | None:
    try:
        value = float(value)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def experiment_sweeps(inputs: ReportInputs) -> dict[str, Sweep]:
    """The experiments `dvc repro` ran, then the sweeps by hand with a summary over their seeds under
    another name (e.g. `block`), by name."""
    found = {sweep.name: sweep for sweep in inputs.experiments}
    found.update({sweep.name: sweep for sweep in inputs.sweeps
                  if sweep.summary is not None and sweep.name not in found})
    return found


def origin(sweep: Sweep) -> str:
    """How the table was made: its stage and sizes, or the sweep command."""
    stage = sweep.info.get("stage")
    if not stage:
        return f"{COMMAND.format(sweep.name)} → {sweep.summary_csv}"
    sizes = " ".join(sweep.info.get("sizes") or []) or "the profile's sizes"
    return f"dvc repro {stage} ({sizes}) → {sweep.summary_csv}"


def setting_keys(sweep: Sweep) -> list[str]:
    return [key for key in sweep.swept if key != SEED]


def matching_row(sweep: Sweep, setting: dict[str, str]):
    """The summary row of `setting` (swept key -> value), or None."""
    for _, row in sweep.summary.iterrows():
        if all(key in row and same_value(row[key], value) for key, value in setting.items()):
            return row
    return None


def shown_metrics(sweep: Sweep) -> list[tuple[str, str]]:
    """The metrics the sweep measured (a segmentation sweep has no RMSE)."""
    return [(metric, title) for metric, title in SHOWN_METRICS
            if f"{metric}_mean" in sweep.summary and sweep.summary[f"{metric}_mean"].map(number).notna().any()]


def mean_std_cell(sweep: Sweep, row, metric: str) -> Cell:
    mean, std = number(row[f"{metric}_mean"]), number(row[f"{metric}_std"])
    text = format_number(mean) if std is None else f"{format_number(mean)} ± {format_number(std)}"
    setting = ", ".join(f"{key}={row[key]}" for key in setting_keys(sweep))
    return Cell(text, "ours", f"{sweep.summary_csv}#{setting}:{metric}_mean", mean, 4,
                note=f"{int(row['seeds'])} seed(s)" + ("" if std is not None else "; no spread with one seed")
                + (f" at {' '.join(sweep.info['sizes'])}" if sweep.info.get("sizes") else ""))


def over_seeds(inputs: ReportInputs, name: str, setting: dict[str, str], metric: str) -> Cell:
    """Our mean ± std over the seeds of `setting` (swept key -> value) in experiment `name`: what the
    headline tables (Fig. 2, Table B.4) show beside their single run."""
    sweep = experiment_sweeps(inputs).get(name)
    row = None if sweep is None else matching_row(sweep, setting)
    if row is None or f"{metric}_mean" not in row or number(row[f"{metric}_mean"]) is None:
        return Cell(NOT_COMPARABLE, "ours", note=f"not in experiment {name}")
    return mean_std_cell(sweep, row, metric)


def seeds_note(inputs: ReportInputs, name: str) -> str:
    """Where a headline table's "over the seeds" column comes from, and at which sizes."""
    sweep = experiment_sweeps(inputs).get(name)
    if sweep is None:
        return f"Over the seeds: experiment {name} was not run."
    sizes = " ".join(sweep.info.get("sizes") or [])
    return (f"Over the seeds: mean ± sample std of experiment {name} ({sweep.summary_csv})"
            + (f", every point trained at {sizes}, so below the single run's sizes" if sizes else "") + ".")


def spread_cell(row, metric: str) -> Cell:
    exceeds = row[f"{metric}_exceeds_spread"]
    if isinstance(exceeds, str):
        exceeds = exceeds.strip().lower() == "true"
    if exceeds is None or (isinstance(exceeds, float) and math.isnan(exceeds)):
        return Cell(NOT_COMPARABLE, "derived")
    return Cell("yes" if bool(exceeds) else "no", "derived", note="|difference| > the two settings' std together")


def thesis_value(name: str, row, metric: str) -> thesis.ThesisValue | None:
    """The thesis's number for a setting, where it prints one: Fig. 2's mean IoU, Table B.4's errors."""
    if name == "networks" and metric == "val_mean_iou":
        return thesis.MEAN_IOU.get(str(row.get("model")))
    if name == "roughness_grid" and metric in ("val_rmse", "val_rmsle"):
        entry = thesis.ROUGHNESS_ERRORS.get(f"{row.get('optimizer')}-{row.get('loss')}", {})
        return entry.get(metric.removeprefix("val_"))
    return None


def experiment_table(sweep: Sweep) -> Table:
    """One experiment: a row per setting, each metric as mean ± std over the seeds, its difference to
    the reference setting and whether that exceeds the seed spread (and the thesis's value where given)."""
    keys, metrics = setting_keys(sweep), shown_metrics(sweep)
    with_thesis = {metric for metric, _ in metrics
                   if any(thesis_value(sweep.name, row, metric) for _, row in sweep.summary.iterrows())}
    columns = [*keys, "seeds", "failed"]
    for metric, title in metrics:
        columns += ([f"{title}: thesis"] if metric in with_thesis else []) + [
            f"{title}: ours", f"{title}: − reference", f"{title}: beyond the seed spread"]
    rows = []
    for _, row in sweep.summary.iterrows():
        reference = str(row["reference"]).strip().lower() == "true"
        cells = [label(row[key], "the reference (the study's setting)" if reference and index == 0 else "")
                 for index, key in enumerate(keys)]
        cells += [label(int(row["seeds"])), label(int(row["failed"]))]
        for metric, _ in metrics:
            if metric in with_thesis:
                quoted = thesis_value(sweep.name, row, metric)
                cells.append(thesis_cell(quoted) if quoted else Cell("not given", "thesis"))
            difference = number(row[f"{metric}_difference"])
            cells += [mean_std_cell(sweep, row, metric),
                      Cell(NOT_COMPARABLE if difference is None else format_number(difference, signed=True),
                           "derived", value=difference, note="the reference" if reference else ""),
                      spread_cell(row, metric)]
        rows.append(cells)
    figure = sweep.info.get("figure") or "no thesis figure named"
    notes = ["Mean ± sample std over the seeds; the reference is the study's setting. A difference is a claim "
             "only where it exceeds the seed spread (the mean ± std intervals do not overlap)."]
    if sweep.info.get("sizes"):
        notes.append(f"Every point trained at {' '.join(sweep.info['sizes'])} (experiments.* of the profile, to fit "
                     "its time budget): smaller than the pipeline's own trainings above.")
    seconds = sweep.frame["seconds"].map(number).dropna() if "seconds" in sweep.frame else []
    if len(seconds):
        notes.append(f"{len(seconds)} jobs in {seconds.sum():.0f} s (a job that copied a finished training of the same "
                     "fingerprint takes about a second).")
    return Table(f"experiment-{sweep.name}", f"{figure}: experiment {sweep.name}, over the seeds", figure,
                 origin(sweep), tuple(columns), rows, notes)


def verdict(claim: thesis.Claim, sweeps: dict[str, Sweep]) -> tuple[Cell, Cell, Cell, str]:
    """(better setting's mean ± std, the other's, the difference, the verdict) of one thesis claim."""
    sweep = sweeps.get(claim.experiment)
    missing = (Cell(NOT_COMPARABLE), Cell(NOT_COMPARABLE), Cell(NOT_COMPARABLE))
    if sweep is None:
        return (*missing, f"not run: {COMMAND.format(claim.experiment)} (or dvc repro experiment@{claim.experiment})")
    better, than = matching_row(sweep, claim.better), matching_row(sweep, claim.than)
    if better is None or than is None:
        return (*missing, "not decided: the sweep does not have both settings")
    high, low = number(better[f"{claim.metric}_mean"]), number(than[f"{claim.metric}_mean"])
    spreads = [number(better[f"{claim.metric}_std"]), number(than[f"{claim.metric}_std"])]
    if high is None or low is None:
        return (*missing, "not decided: the metric is missing")
    difference = high - low
    cells = (mean_std_cell(sweep, better, claim.metric), mean_std_cell(sweep, than, claim.metric),
             Cell(format_number(difference, signed=True), "derived", value=difference,
                  note="the thesis's preferred setting − the other"))
    if None in spreads:
        return (*cells, "not decided: one seed, no spread")
    if abs(difference) <= sum(spreads):
        return (*cells, "not decided: within the seed spread")
    return (*cells, "supports" if (difference > 0) == claim.higher_is_better else "contradicts")


def conclusions_table(inputs: ReportInputs) -> Table:
    """The study's conclusions (thesis.CLAIMS), each with our experiment's verdict."""
    sweeps = experiment_sweeps(inputs)
    rows = []
    for claim in thesis.CLAIMS:
        better, than, difference, decided = verdict(claim, sweeps)
        metric = dict(SHOWN_METRICS).get(claim.metric, claim.metric)
        rows.append([label(claim.experiment), label(claim.statement, claim.reference),
                     label(f"{metric}, {'higher' if claim.higher_is_better else 'lower'} is better"),
                     better, than, difference, label(decided)])
    notes = ["Supports / contradicts only where the difference exceeds the seed spread (the two mean ± std "
             "intervals do not overlap); on the embedded default the data are synthetic, so a contradiction says as "
             "much about the data as about the method."]
    sized = [name for name, sweep in sweeps.items() if sweep.info.get("sizes")]
    if sized:
        notes.append(f"Experiments {', '.join(sized)} trained their points at the profile's smaller sizes (each "
                     "table names them): a verdict there is about those short trainings, not the study's.")
    return Table("study-conclusions", "The study's conclusions, tested over the seeds",
                 "Fig. 2, 4, 6, B.4, B.6, B.7, C.3, Table B.4",
                 "dvc repro experiment@<name> → experiments/<name>/summary.csv (or python -m src.sweep "
                 "+experiment=<name> → reports/sweeps/<name>/)",
                 ("experiment", "the thesis concludes", "metric", "its preferred setting", "the other setting",
                  "difference", "our runs"), rows,
                 notes)


def all_experiment_tables(inputs: ReportInputs) -> list[Table]:
    return [conclusions_table(inputs), *(experiment_table(sweep) for sweep in experiment_sweeps(inputs).values())]
