"""The study's experiments in the report (conf/experiment/, python -m src.sweep +experiment=<name>):
each sweep table that has a summary over its seeds, under its thesis figure, with every setting's mean
± std and its difference to the study's setting; and the study's conclusions (thesis.CLAIMS) tested on
them over the seeds (src/statistics.py): a paired t-test where the two settings share their seeds,
Welch's otherwise, Holm's correction across every claim of the report, supported or contradicted
where the adjusted p < 0.05, otherwise not decided."""

from __future__ import annotations

import math
from dataclasses import replace

from src.report import thesis
from src.report.cells import Cell, Table, label, not_measured, thesis_cell
from src.report.epochs import sweep_epochs
from src.report.formatting import NOT_COMPARABLE, format_number
from src.report.inputs import INIT_COMPARISON, ReportInputs, Sweep
from src.statistics import (
    ALPHA,
    CONFIDENCE,
    POWER,
    SEED,
    Comparison,
    compare,
    holm,
    mean_and_std,
    same_value,
    seed_values,
    verdict,
)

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


def is_reference(row) -> bool:
    """Whether a summary row is its sweep's reference setting (summary.csv writes True / False)."""
    return str(row["reference"]).strip().lower() == "true"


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
    epochs = sweep_epochs(sweep, inputs.params)
    return (f"Over the seeds: mean ± sample std of experiment {name} ({sweep.summary_csv})"
            + (f", every point trained at {sizes}, so below the single run's sizes" if sizes else "") + "."
            + (f" {epochs}" if epochs else ""))


def p_cell(row, metric: str) -> Cell:
    p = number(row.get(f"{metric}_p"))
    return Cell(NOT_COMPARABLE if p is None else format_p(p), "derived", value=p,
                note="t-test over the seeds against the reference, not adjusted for the other rows")


def format_p(p: float) -> str:
    """p to 4 decimals; below 0.0001 as "< 0.0001"."""
    return "< 0.0001" if p < 1e-4 else f"{p:.4f}"


def thesis_value(name: str, row, metric: str) -> thesis.ThesisValue | None:
    """The thesis's number for a setting, where it prints one: Fig. 2's mean IoU, Table B.4's errors."""
    if name == "networks" and metric == "val_mean_iou":
        return thesis.MEAN_IOU.get(str(row.get("model")))
    if name == "roughness_grid" and metric in ("val_rmse", "val_rmsle"):
        entry = thesis.ROUGHNESS_ERRORS.get(f"{row.get('optimizer')}-{row.get('loss')}", {})
        return entry.get(metric.removeprefix("val_"))
    return None


def experiment_table(sweep: Sweep, params: object) -> Table:
    """One experiment: a row per setting, each metric as mean ± std over the seeds, its difference to
    the reference setting and its t-test's p over the seeds (and the thesis's value where given);
    `params`: params.yaml's, for the epoch the points are scored at where their jobs do not set it."""
    keys, metrics = setting_keys(sweep), shown_metrics(sweep)
    with_thesis = {metric for metric, _ in metrics
                   if any(thesis_value(sweep.name, row, metric) for _, row in sweep.summary.iterrows())}
    columns = [*keys, "seeds", "failed"]
    for metric, title in metrics:
        columns += ([f"{title}: thesis"] if metric in with_thesis else []) + [
            f"{title}: ours", f"{title}: − reference", f"{title}: p"]
    rows = []
    for _, row in sweep.summary.iterrows():
        reference = is_reference(row)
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
                      p_cell(row, metric)]
        rows.append(cells)
    figure = sweep.info.get("figure") or "no thesis figure named"
    notes = ["Mean ± sample std over the seeds; the reference is the study's setting. p: a t-test of each setting "
             "against the reference over the seeds (paired where they share their seeds), not adjusted; the "
             "conclusions table above adjusts across every claim."]
    if sweep.info.get("sizes"):
        notes.append(f"Every point trained at {' '.join(sweep.info['sizes'])} (experiments.* of the profile, to fit "
                     "its time budget): smaller than the pipeline's own trainings above.")
    epochs = sweep_epochs(sweep, params)
    if epochs:
        notes.append(epochs)
    seconds = sweep.frame["seconds"].map(number).dropna() if "seconds" in sweep.frame else []
    if len(seconds):
        notes.append(f"{len(seconds)} jobs in {seconds.sum():.0f} s (a job that copied a finished training of the same "
                     "fingerprint takes about a second).")
    return Table(f"experiment-{sweep.name}", f"{figure}: experiment {sweep.name}, over the seeds", figure,
                 origin(sweep), tuple(columns), rows, notes)


def arm(sweeps: dict[str, Sweep], inputs: ReportInputs, claim: thesis.Claim, setting: dict[str, str]
        ) -> tuple[dict[int, float], Cell] | None:
    """seed -> value of claim.metric for `setting`, and its mean ± std cell; None when not run."""
    if claim.experiment == thesis.INIT_COMPARISON:
        name = init_arm(inputs.init_comparison, setting["weights"])
        values = init_seed_values(inputs.init_comparison, name, claim.metric)
        cell = init_over_seeds(inputs.init_comparison, name, claim.metric)
        if name != setting["weights"]:
            cell = replace(cell, note=f"{cell.note}; '{name}' (stage pretrain) stands in for {setting['weights']}")
        return (values, cell) if values else None
    sweep = sweeps.get(claim.experiment)
    row = None if sweep is None else matching_row(sweep, setting)
    if row is None:
        return None
    if claim.metric not in sweep.frame.columns:          # a table written before the pipeline had the metric
        return {}, not_measured()
    jobs = [job for _, job in sweep.frame.iterrows()
            if all(key in job and same_value(job[key], value) for key, value in setting.items())
            and not (isinstance(job.get("error"), str) and job["error"])]
    return seed_values(jobs, claim.metric), mean_std_cell(sweep, row, claim.metric)


def init_arm(comparison: dict, name: str) -> str:
    """The weights compare_init trained that stand for the study's `name`: that file when it was given,
    else its stand-in of the pretrain stage (thesis.INIT_STAND_INS)."""
    trained = comparison.get("results", {})
    return name if name in trained else thesis.INIT_STAND_INS.get(name, name)


def init_seed_values(comparison: dict, name: str, metric: str = "val_mean_iou") -> dict[int, float]:
    """seed -> `metric` of stage compare_init's training from weights file `name`, at the epoch its
    checkpoint rule kept (segmentation_training.checkpoint_rule)."""
    return {int(result["seed"]): float(result[metric]) for result in comparison.get("results", {}).get(name, [])}


def init_over_seeds(comparison: dict, name: str, metric: str = "val_mean_iou") -> Cell:
    """Mean ± sample std over the seeds of `metric` fine-tuned from weights file `name`."""
    values = init_seed_values(comparison, name, metric)
    mean, spread = mean_and_std(list(values.values()))
    if mean is None:
        return not_measured()
    text = format_number(mean) if spread is None else f"{format_number(mean)} ± {format_number(spread)}"
    return Cell(text, "ours", f"{INIT_COMPARISON}#results.{name}", mean, 4,
                note=f"{len(values)} seed(s), each at the epoch its checkpoint rule kept")


def not_run(claim: thesis.Claim) -> str:
    if claim.experiment == thesis.INIT_COMPARISON:
        return ("not run: stage compare_init needs two weights files (init_comparison.weights.cityscapes=PATH "
                "init_comparison.weights.sun_rgbd=PATH, or the pretrain stage's scenes and materials)")
    return f"not run: {COMMAND.format(claim.experiment)} (or dvc repro experiment@{claim.experiment})"


def claim_comparisons(inputs: ReportInputs) -> list[tuple[thesis.Claim, tuple | None, Comparison | None]]:
    """Each claim with its two arms (None: not run) and their comparison."""
    sweeps, found = experiment_sweeps(inputs), []
    for claim in thesis.CLAIMS:
        arms = tuple(arm(sweeps, inputs, claim, setting) for setting in (claim.better, claim.than))
        if None in arms:
            found.append((claim, arms, None))
        else:
            found.append((claim, arms, compare(arms[0][0], arms[1][0])))
    return found


def interval_cell(comparison: Comparison) -> Cell:
    if comparison.difference is None:
        return Cell(NOT_COMPARABLE, "derived")
    text = format_number(comparison.difference, signed=True)
    if comparison.ci_low is not None:
        text += f" [{format_number(comparison.ci_low, signed=True)}, {format_number(comparison.ci_high, signed=True)}]"
    return Cell(text, "derived", value=comparison.difference,
                note=f"the thesis's preferred setting − the other; {CONFIDENCE:.0%} interval, {comparison.test}")


def decision(claim: thesis.Claim, arms, comparison: Comparison | None, adjusted: float | None) -> str:
    if None in arms:
        return not_run(claim)
    if not all(values for values, _ in arms):
        return (f"not measured: no {claim.metric} in experiment {claim.experiment}'s table"
                + (" (its points were not scored on the camera split: sweep.camera_dir)"
                   if claim.metric.startswith("camera_") else ""))
    if comparison.p is None:
        return f"not decided: {comparison.reason}"
    found = verdict(comparison, adjusted, claim.higher_is_better)
    if found != "not decided":
        return found
    return f"not decided: Holm-adjusted p ≥ {ALPHA}"


def measured_cells(arms, comparison: Comparison | None, adjusted_p: float | None, tested: int) -> list[Cell]:
    """The two settings' mean ± std, the difference with its interval, p, Holm's p and the detectable difference."""
    cells = [arm_found[1] if arm_found else Cell(NOT_COMPARABLE) for arm_found in (arms or (None, None))]
    if comparison is None:
        return cells + [Cell(NOT_COMPARABLE) for _ in range(4)]
    return cells + [
        interval_cell(comparison),
        Cell(NOT_COMPARABLE if comparison.p is None else format_p(comparison.p), "derived", value=comparison.p,
             note=comparison.test),
        Cell(NOT_COMPARABLE if adjusted_p is None else format_p(adjusted_p), "derived", value=adjusted_p,
             note=f"Holm over the {tested} tested claims"),
        Cell(NOT_COMPARABLE if comparison.detectable is None else format_number(comparison.detectable), "derived",
             value=comparison.detectable, note=f"|difference| found with probability {POWER:.0%} at α = {ALPHA}")]


def experiment_cell(name: str, sweeps: dict[str, Sweep], figures: set[str]) -> Cell:
    """A claim's experiment, linked to its curves where the report draws them, else to its table."""
    if name in figures:
        return Cell(name, href=f"#seed-curves-{name}", note="its curves over the seeds")
    return Cell(name, href=f"#experiment-{name}") if name in sweeps else label(name)


def conclusions_table(inputs: ReportInputs, figures: set[str] = frozenset()) -> Table:
    """The study's conclusions (thesis.CLAIMS), each tested over the seeds, Holm-adjusted across all of them;
    `figures`: the experiments whose curves the report draws."""
    found = claim_comparisons(inputs)
    adjusted = holm([None if comparison is None else comparison.p for _, _, comparison in found])
    tested = sum(p is not None for p in adjusted)
    sweeps = experiment_sweeps(inputs)
    rows = [[experiment_cell(claim.experiment, sweeps, figures), label(claim.statement, claim.reference),
             label(f"{dict(SHOWN_METRICS).get(claim.metric, claim.metric)}, "
                   f"{'higher' if claim.higher_is_better else 'lower'} is better"),
             *measured_cells(arms, comparison, adjusted_p, tested),
             label(decision(claim, arms, comparison, adjusted_p))]
            for (claim, arms, comparison), adjusted_p in zip(found, adjusted, strict=True)]
    notes = [f"Each claim is a t-test over the seeds: paired on the per-seed differences where the two settings "
             f"share their seeds, Welch's otherwise. The p-values are adjusted by Holm's method across every tested "
             f"row; a claim is supported (or contradicted) where the adjusted p < {ALPHA} and the difference points "
             f"the thesis's way (or the other way). \"Detectable\": the smallest true difference these seeds would "
             f"find with probability {POWER:.0%} at α = {ALPHA}; a smaller one may exist unseen.",
             "On the embedded default the data are synthetic, so a contradiction says as much about the data as about "
             "the method.",
             "Every point, and every seed of stage compare_init, is scored at the epoch its training's checkpoint rule "
             "kept (each experiment's table below names the rule and the schedule)."]
    sized = [name for name, sweep in experiment_sweeps(inputs).items() if sweep.info.get("sizes")]
    if sized:
        notes.append(f"Experiments {', '.join(sized)} trained their points at the profile's smaller sizes (each "
                     "table names them): a verdict there is about those short trainings, not the study's.")
    return Table("study-conclusions", "The study's conclusions, tested over the seeds",
                 "Sec. III-B, Fig. 2, 4, 6, B.4, B.6, B.7, C.2, C.3, Table I, Table B.4",
                 "dvc repro experiment@<name> → experiments/<name>/results.csv (or python -m src.sweep "
                 "+experiment=<name> → reports/sweeps/<name>/); stage compare_init → models/init/comparison.json",
                 ("experiment", "the thesis concludes", "metric", "its preferred setting", "the other setting",
                  "difference [95 % interval]", "p", "p (Holm)", "detectable at 80 % power", "our runs"), rows,
                 notes)


def all_experiment_tables(inputs: ReportInputs, figures: set[str] = frozenset()) -> list[Table]:
    return [conclusions_table(inputs, figures),
            *(experiment_table(sweep, inputs.params) for sweep in experiment_sweeps(inputs).values())]
