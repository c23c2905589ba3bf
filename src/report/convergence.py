"""The convergence targets, judged on what the stages (and, for the deployed trainings' seed spread, one
sweep by hand) wrote: whether a number here can carry a conclusion. docs/performance.md, "Convergence and
reproducibility targets", has the targets and the commands that measure them."""

from __future__ import annotations

from src.core.config.models import TRAINED_NETWORKS
from src.report.cells import Cell, Table, derived, label, ours
from src.report.experiments import experiment_sweeps, is_reference, matching_row, number, origin, setting_keys
from src.report.formatting import format_number
from src.report.inputs import ReportInputs, Sweep
from src.report.performance import PERFORMANCE_DOC, yes_no

SEED_STD = 0.02            # the deployed networks' val mIoU: standard deviation over the seeds, at most
REFERENCE_ARM = 0.40       # every segmentation experiment's reference arm: SegNet val mIoU, at least
BRANCH_SHARE = 0.80        # the deployed branch's val RMSE as a share of the mean baseline's, at most
RANGE_RATIO = 0.5          # the deployed branch's p99 predicted / p99 true, at least
SEED_SWEEP = "deployed_seeds"                        # conf/experiment/deployed_seeds.yaml
SEED_COMMAND = "python -m src.sweep +experiment=deployed_seeds"
ROUGHNESS_METRICS = "metrics/roughness.json"


def summary_cell(sweep: Sweep, row, column: str) -> Cell | None:
    """The number in `column` of a summary row, cited as the report cites a sweep's numbers."""
    value = number(row[column]) if column in row else None
    if value is None:
        return None
    return Cell(format_number(value, 3), "ours", f"{sweep.summary_csv}#{setting_of(sweep, row)}:{column}", value, 3)


def setting_of(sweep: Sweep, row) -> str:
    return ", ".join(f"{key}={row[key]}" for key in setting_keys(sweep) if key in row)


def seed_spread_rows(inputs: ReportInputs) -> list[list[Cell]]:
    sweep = experiment_sweeps(inputs).get(SEED_SWEEP)
    rows = []
    for network in TRAINED_NETWORKS:
        target = label(f"{network}: std of the deployed training's val mIoU over the seeds ≤ {SEED_STD:g}")
        row = None if sweep is None else matching_row(sweep, {"model": network})
        if row is None:
            rows.append([target, label("not measured in this run"), label(f"run `{SEED_COMMAND}`"), label("—")])
            continue
        spread, mean = summary_cell(sweep, row, "val_mean_iou_std"), summary_cell(sweep, row, "val_mean_iou_mean")
        where = label(f"{int(number(row['seeds']) or 0)} seed(s), mean {mean.text if mean else 'n/a'}; "
                      f"{origin(sweep)} (a sweep by hand is as current as its run)")
        if spread is None:
            rows.append([target, label("no spread: fewer than two seeds"), where, label("—")])
            continue
        rows.append([target, spread, where, yes_no(spread.value <= SEED_STD)])
    return rows


def reference_arm_row(inputs: ReportInputs) -> list[list[Cell]]:
    arms = []
    for sweep in inputs.experiments:
        if sweep.summary is None or "val_mean_iou_mean" not in sweep.summary:
            continue
        reference = [row for _, row in sweep.summary.iterrows() if is_reference(row)]
        cell = summary_cell(sweep, reference[0], "val_mean_iou_mean") if reference else None
        if cell is not None:                     # a roughness experiment has no mIoU
            arms.append((cell, sweep, reference[0]))
    if not arms:
        return []
    cell, sweep, row = min(arms, key=lambda arm: arm[0].value)
    return [[label(f"every segmentation experiment's reference arm: SegNet val mIoU ≥ {REFERENCE_ARM:g} (the lowest)"),
             cell, label(f"{sweep.name}'s reference ({setting_of(sweep, row)}), the lowest of {len(arms)} experiments"),
             yes_no(cell.value >= REFERENCE_ARM)]]


def branch_rows(inputs: ReportInputs) -> list[list[Cell]]:
    name = inputs.roughness["selected"]
    model = inputs.roughness["models"].get(name)
    summary = inputs.roughness_summaries.get(name)
    if model is None or summary is None:
        return [[label(f"the deployed branch ({name}) against the mean baseline"), label("not in this run"),
                 label(ROUGHNESS_METRICS), label("—")]]
    baseline = float(inputs.roughness["baseline"]["rmse"])
    share = float(model["rmse"]) / baseline
    rows = [[label(f"the deployed branch ({name}): val RMSE ≤ {BRANCH_SHARE:g} of the mean baseline's"),
             derived(share, 3, f"{ROUGHNESS_METRICS}: models.{name}.rmse / baseline.rmse"),
             label(f"{format_number(float(model['rmse']), 4)} / {format_number(baseline, 4)} cm"),
             yes_no(share <= BRANCH_SHARE)]]
    ratio = summary.get("val_range_ratio")
    if ratio is not None:
        rows.append([label(f"the deployed branch ({name}): range ratio (p99 predicted / p99 true) ≥ {RANGE_RATIO:g}"),
                     ours(summary, f"models/rough/{name}/summary.json", "val_range_ratio", 3),
                     label("the kept epoch, on the val split"), yes_no(float(ratio) >= RANGE_RATIO)])
    return rows


def convergence_table(inputs: ReportInputs) -> Table:
    rows = [*seed_spread_rows(inputs), *reference_arm_row(inputs), *branch_rows(inputs)]
    return Table("convergence-targets", "Convergence targets", PERFORMANCE_DOC,
                 f"experiments/<name>/summary.csv, {ROUGHNESS_METRICS}, models/rough/<branch>/summary.json, and the "
                 f"sweep {SEED_SWEEP} when it is under the sweeps folder", ("target", "measured", "where", "met"), rows,
                 ["The data's bytes across CPUs are judged in \"This run against the committed one\"; the time of a "
                  "cold `make repro` is in docs/performance.md (a run cannot time itself from a cold start)."])
