"""Which epoch a training's scores are of. A training keeps the weights of the epoch its checkpoint
rule selects (src/train/checkpoint_rule.py: `best_val` or `last`), and its summary.json names the
rule and the learning-rate schedule it trained with (src/train/schedule.py) and holds that epoch.
Every table and curve of the report that shows a training's score names that epoch with the phrases
below, e.g. "epoch 9 of 12, the best val epoch (checkpoint_rule:
best_val, highest val mean IoU), lr_schedule: cosine"."""

from __future__ import annotations

from src.core.config.training import RANKING
from src.report.inputs import INIT_MODELS, ROUGHNESS_MODELS, SEGMENTATION_MODELS, ReportInputs, Sweep

METRIC_TITLES = {"val_mean_iou": "val mean IoU", "val_rmse": "val RMSE"}
# the metrics a sweep table holds, by the training that measured them
PART_METRICS = {"segmentation": ("val_mean_iou", "val_class_average_accuracy"),
                "roughness": ("val_rmse", "val_rmsle", "val_range_ratio")}
PARTS = {"segmentation": "segmentation_training", "roughness": "roughness_training"}


def rule_phrase(rule: str, training: str) -> str:
    """What `rule` keeps for `training` (segmentation | roughness), in words."""
    if rule == "best_val":
        metric, higher_is_better = RANKING[training]
        return (f"the best val epoch (checkpoint_rule: best_val, {'highest' if higher_is_better else 'lowest'} "
                f"{METRIC_TITLES.get(metric, metric)})")
    if rule == "last":
        return "the last epoch (checkpoint_rule: last)"
    return f"checkpoint_rule: {rule}"


def kept_epoch(summary: dict, curve, training: str) -> str:
    """"epoch 9 of 12, the best val epoch (...), lr_schedule: cosine" of one trained folder: its
    summary.json (the kept epoch, the rule, the schedule) and history.tsv (the epochs trained)."""
    return (f"epoch {int(summary['epoch'])} of {int(curve['epoch'].max())}, "
            f"{rule_phrase(summary['checkpoint_rule'], training)}, lr_schedule: {summary['lr_schedule']}")


def segmentation_epoch(inputs: ReportInputs, network: str) -> str:
    return kept_epoch(inputs.segmentation_summaries[network], inputs.segmentation_curves[network], "segmentation")


def init_epoch(inputs: ReportInputs, name: str) -> str:
    return kept_epoch(inputs.init_summaries[name], inputs.init_curves[name], "segmentation")


def roughness_epoch(inputs: ReportInputs, name: str) -> str:
    return kept_epoch(inputs.roughness_summaries[name], inputs.roughness_curves[name], "roughness")


def stale_rules(inputs: ReportInputs, group: str) -> list[str]:
    """A warning per rule found in the trained folders of `group` (segmentation | init | roughness) that
    is not the one params.yaml sets now: those trainings are older than params.yaml."""
    training, summaries, folder = {"segmentation": ("segmentation", inputs.segmentation_summaries, SEGMENTATION_MODELS),
                                   "init": ("segmentation", inputs.init_summaries, INIT_MODELS),
                                   "roughness": ("roughness", inputs.roughness_summaries, ROUGHNESS_MODELS)}[group]
    wanted = getattr(inputs.params, PARTS[training]).checkpoint_rule
    stale: dict[str, list[str]] = {}
    for name, summary in summaries.items():
        if summary["checkpoint_rule"] != wanted:
            stale.setdefault(summary["checkpoint_rule"], []).append(name)
    return [f"Stale training: params.yaml sets {PARTS[training]}.checkpoint_rule = {wanted}, but {folder}/"
            f"{names[0] if len(names) == 1 else '{' + ', '.join(names) + '}'}/summary.json kept the epoch by {rule}: "
            "older than params.yaml; rerun `dvc repro`."
            for rule, names in stale.items()]


def override_values(sweep: Sweep, key: str) -> set[str]:
    """The values the jobs of `sweep` set `key` to on their command line (none: params.yaml's)."""
    frame = sweep.frame
    values = set()
    for overrides in (frame["overrides"] if "overrides" in frame else []):
        for item in str(overrides).split() if isinstance(overrides, str) else []:
            name, _, value = item.partition("=")
            if name.lstrip("+~") == key:
                values.add(value)
    return values


def sweep_setting(sweep: Sweep, params: object, part: str, name: str) -> str:
    """`<part>.<name>` of a sweep's points: the one its jobs set, else params.yaml's."""
    values = override_values(sweep, f"{part}.{name}")
    if len(values) > 1:
        return "as each setting sets it"
    return next(iter(values)) if values else str(getattr(getattr(params, part), name))


def sweep_epochs(sweep: Sweep, params: object) -> str:
    """Which epoch an experiment's points are scored at, for each training its table measures."""
    parts = []
    for training, metrics in PART_METRICS.items():
        if not any(f"{metric}_mean" in sweep.summary and sweep.summary[f"{metric}_mean"].notna().any()
                   for metric in metrics):
            continue
        part = PARTS[training]
        rule, lr, epochs = (sweep_setting(sweep, params, part, key) for key in ("checkpoint_rule", "lr_schedule",
                                                                                "epochs"))
        parts.append(f"{training}: {rule_phrase(rule, training)} of {epochs} epochs, lr_schedule: {lr}")
    if not parts:
        return ""
    return ("Each point's scores are those of the epoch its training kept, not necessarily the last one: "
            + "; ".join(parts) + " (its jobs' overrides, else params.yaml).")
