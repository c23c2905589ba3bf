"""The study's solver settings in the report: each as the study ran it in Caffe, converted to this
project's losses (src/core/config/caffe_solver.py), and the value params.yaml trained with. A value that
departs from the converted one is marked "ours, not the study's", beside an experiment's result for
both values where one compares them (a departure is a choice measured over the seeds)."""

from __future__ import annotations

from src.core.config.caffe_solver import study_settings
from src.report.cells import Cell, Table, label
from src.report.experiments import experiment_sweeps, matching_row, mean_std_cell
from src.report.formatting import NOT_COMPARABLE
from src.report.inputs import ReportInputs, Sweep
from src.statistics import same_value

MIN_SEEDS = 5          # a departure from the study's value is a choice measured over at least this many seeds
TRAININGS = ("segmentation_training", "roughness_training")
# Beside the solver's keys, per training: the rate over the epochs, where the study ran Caffe's `fixed`
# lr_policy (Sec. III-A, "a constant learning rate"; the branch "with the same setting", Sec. III-B),
# and which epoch's weights are scored, which the study does not say (None).
EPOCH_SETTINGS = {**{f"{training}.lr_schedule": ("fixed (lr_policy)", "constant") for training in TRAININGS},
                  **{f"{training}.checkpoint_rule": None for training in TRAININGS},
                  "roughness_training.berhu_fraction": (0.2, 0.2)}    # Sec. III-B: c = 0.2 max |e|
NOT_STATED = "not stated"


def params_value(params: object, key: str) -> object:
    for part in key.split("."):
        params = getattr(params, part)
    return params


def same_setting(ours: object, study: object) -> bool:
    if isinstance(study, list):
        return isinstance(ours, list) and len(ours) == len(study) and all(map(same_setting, ours, study))
    return same_value(ours, study)


def comparing_sweep(inputs: ReportInputs, key: str, values: tuple[object, object]) -> tuple[Sweep, list] | None:
    """The first experiment that swept `key` over both values, with its two summary rows (ours, the study's)."""
    for sweep in experiment_sweeps(inputs).values():
        if key not in sweep.swept:
            continue
        others = {other: row[other] for _, row in sweep.summary.iterrows() for other in sweep.swept
                  if other not in (key, "seed") and bool(row["reference"])}
        rows = [matching_row(sweep, {**others, key: str(value)}) for value in values]
        if all(row is not None for row in rows):
            return sweep, rows
    return None


def metric_of(key: str) -> str:
    return "val_mean_iou" if key.startswith("segmentation_training.") else "val_rmse"


def evidence(inputs: ReportInputs, key: str, ours: object, converted: object) -> list[Cell]:
    """Our value's and the converted value's result in the experiment that compares them."""
    found = comparing_sweep(inputs, key, (ours, converted))
    if found is None:
        return [Cell(NOT_COMPARABLE, note="no experiment compares the two values"), Cell(NOT_COMPARABLE), label("—")]
    sweep, rows = found
    metric = metric_of(key)
    seeds = min(int(row["seeds"]) for row in rows)
    measured = (f"experiment {sweep.name}, {metric}, {seeds} seeds" +
                ("" if seeds >= MIN_SEEDS else f": fewer than the {MIN_SEEDS} a departure needs"))
    return [mean_std_cell(sweep, rows[0], metric), mean_std_cell(sweep, rows[1], metric), label(measured)]


def shown(value: object) -> str:
    if isinstance(value, str):
        return value
    return ", ".join(f"{item:g}" for item in value) if isinstance(value, list) else f"{value:g}"


def not_stated_row(params: object, key: str) -> list[Cell]:
    """A key the study does not state: ours is ours, with nothing to compare it with."""
    return [label(key), label(NOT_STATED, "the study does not say which epoch's weights it reports"), label("—"),
            label(shown(params_value(params, key))), label("ours (the study does not say)"), Cell("—"), Cell("—"),
            label("—")]


def study_settings_table(inputs: ReportInputs) -> Table:
    params, rows = inputs.params, []
    for key, settings in {**study_settings(params.roughness.patch_size), **EPOCH_SETTINGS}.items():
        if settings is None:
            rows.append(not_stated_row(params, key))
            continue
        caffe, converted = settings
        ours = params_value(params, key)
        if same_setting(ours, converted):
            rows.append([label(key), label(shown(caffe)), label(shown(converted)), label(shown(ours)),
                         label("the study's"), Cell("—"), Cell("—"), label("—")])
        else:
            rows.append([label(key), label(shown(caffe)), label(shown(converted)), label(shown(ours)),
                         label("ours, not the study's"), *evidence(inputs, key, ours, converted)])
    notes = ["The study's value is its Caffe solver's; the converted value takes the same steps with this project's "
             "losses (docs/training.md, \"From Caffe's settings\"; tested step by step against Caffe's update). The "
             "thesis profile trains with every converted value.",
             "lr_schedule: the study's rate is constant (Caffe's fixed policy); cosine is ours (docs/training.md, "
             "\"Learning-rate schedule\"). checkpoint_rule: which epoch's weights are kept and scored, best_val or "
             "last; the study does not say (docs/training.md, \"Which epoch is kept\")."]
    return Table("study-settings", "The study's solver settings, converted, and the ones trained here",
                 "Sec. III-A, Sec. III-B, App. B.1.3, App. B.2.3",
                 f"params.yaml (profile {params.profile}) and src/core/config/caffe_solver.py",
                 ("key", "the study's (Caffe)", "converted", "params.yaml", "whose", "ours: result",
                  "the converted value: result", "measured in"), rows, notes)
