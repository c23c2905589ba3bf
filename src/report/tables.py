"""The study's tables as rows of cells, the thesis's value beside ours and the difference where the
two are comparable. An "ours" cell carries the file and key its number came from (data-source in
the HTML), so every number of the report can be traced to what a stage wrote."""

from __future__ import annotations

import math
import numbers
import os
from dataclasses import replace
from pathlib import Path

from src.core.terrain_classes import TERRAIN_CLASSES, TERRAIN_LABELS
from src.report import thesis
from src.report.camera import camera_split
from src.report.cells import (
    Cell,
    Table,
    comparability_notes,
    derived,
    difference,
    label,
    not_measured,
    on_real_data,
    ours,
    thesis_cell,
)
from src.report.epochs import init_epoch, roughness_epoch, segmentation_epoch, stale_rules
from src.report.experiments import format_p, init_arm, init_over_seeds, init_seed_values, over_seeds, seeds_note
from src.report.formatting import NOT_COMPARABLE, format_number
from src.report.inputs import (
    INIT_COMPARISON,
    INIT_MODELS,
    PRETRAINED_MODELS,
    ROUGHNESS_METRICS,
    ROUGHNESS_MODELS,
    SEGMENTATION_METRICS,
    SEGMENTATION_MODELS,
    TERRAIN_STATS,
    TIMING,
    ReportInputs,
    Sweep,
    ordered,
)
from src.report.robot import robot_tables
from src.report.thesis import ThesisValue
from src.statistics import compare

# ------------------------------------------------------------------------------------ segmentation

def threshold_mismatch(inputs: ReportInputs) -> list[str]:
    """A warning when params.yaml's confidence threshold is not the one the metrics were computed with."""
    configured = inputs.params.inference.confidence_threshold
    used = inputs.segmentation["threshold"]
    if float(configured) == float(used):
        return []
    return [f"Stale metrics: params.yaml sets inference.confidence_threshold = {configured}, but "
            f"{SEGMENTATION_METRICS} was computed with {used}; rerun `dvc repro evaluate`."]


def figure_2(inputs: ReportInputs) -> Table:
    """Fig. 2: class-average accuracy and mean IoU, SegNet vs ENet, validation set."""
    metrics, threshold = inputs.segmentation, inputs.segmentation["threshold"]
    rows = []
    for network in inputs.networks:
        name = thesis.NETWORK_TITLES.get(network, network)
        for key, title, quoted in (("mean_iou", "mean IoU", thesis.MEAN_IOU),
                                   ("class_average_accuracy", "class-average accuracy", thesis.CLASS_AVERAGE_ACCURACY),
                                   ("pixel_accuracy", "pixel accuracy", {})):
            value = quoted.get(network, ThesisValue(None, "not in the thesis"))
            plain = ours(metrics, SEGMENTATION_METRICS, f"models.{network}.without_threshold.{key}")
            kept = f"weights of {segmentation_epoch(inputs, network)}" if key == "mean_iou" else ""
            rows.append([label(name, kept), label(title), thesis_cell(value), plain,
                         difference(plain.value, value.value, on_real_data(inputs)),
                         ours(metrics, SEGMENTATION_METRICS, f"models.{network}.with_threshold.{key}"),
                         over_seeds(inputs, "networks", {"model": network}, f"val_{key}")])
    return Table("figure-2", "Class-average accuracy and mean IoU, SegNet vs ENet (validation set)", "Fig. 2",
                 f"stage evaluate → {SEGMENTATION_METRICS} (models.<network>.without_threshold / with_threshold)",
                 ("network", "metric", "thesis", "ours", "ours − thesis", f"ours, confidence ≥ {threshold:g}",
                  "ours over the seeds"),
                 rows, [f"Ours without the confidence rule; the last column with it (max softmax < {threshold:g} → "
                        "unlabelled, a miss of the true class). The thesis gives Fig. 2 as a bar chart: its mean IoU "
                        "here is the mean of Table B.3's row; its class-average accuracy has no number in the text.",
                        segmentation_weights_note(inputs), seeds_note(inputs, "networks"), *comparability_notes(inputs),
                        *threshold_mismatch(inputs), *stale_rules(inputs, "segmentation")])


def segmentation_weights_note(inputs: ReportInputs) -> str:
    """Which epoch's weights stage evaluate scored, per network."""
    kept = "; ".join(f"{thesis.NETWORK_TITLES.get(network, network)}: {segmentation_epoch(inputs, network)}"
                     for network in inputs.networks)
    return (f"Stage evaluate scores the weights each training kept ({SEGMENTATION_MODELS}/<network>/summary.json): "
            f"{kept}.")


def table_b3(inputs: ReportInputs) -> Table:
    """Table B.3: per-class IoU of SegNet and ENet; a class absent from the val ground truth is n/a."""
    metrics = inputs.segmentation
    note = metrics["absent_classes"]["note"]
    classes = ordered(metrics["models"][inputs.networks[0]]["without_threshold"]["iou"], TERRAIN_CLASSES)
    rows = []
    for name in classes:
        row = [label(thesis.CLASS_TITLES.get(name, name))]
        for network in inputs.networks:
            quoted = thesis.PER_CLASS_IOU.get(network, {}).get(name, ThesisValue(None, "not in Table B.3"))
            cell = ours(metrics, SEGMENTATION_METRICS, f"models.{network}.without_threshold.iou.{name}",
                        note_if_null=note)
            row += [thesis_cell(quoted), cell, difference(cell.value, quoted.value, on_real_data(inputs))]
        rows.append(row)
    mean_row = [label("mean IoU (classes present)")]
    for network in inputs.networks:
        quoted = thesis.MEAN_IOU.get(network, ThesisValue(None, "not in Table B.3"))
        cell = ours(metrics, SEGMENTATION_METRICS, f"models.{network}.without_threshold.mean_iou")
        mean_row += [thesis_cell(quoted), cell, difference(cell.value, quoted.value, on_real_data(inputs))]
    rows.append(mean_row)
    columns = ["class"]
    for network in inputs.networks:
        title = thesis.NETWORK_TITLES.get(network, network)
        columns += [f"{title}: thesis", f"{title}: ours", f"{title}: ours − thesis"]
    absent = metrics["absent_classes"]["names"]
    notes = ["Without the confidence rule. A class absent from the validation ground truth has no IoU (n/a, "
             "undefined — not 0) and is left out of the mean.", segmentation_weights_note(inputs),
             *comparability_notes(inputs)]
    if absent:
        notes.append(f"Absent from the validation ground truth: {absent}. {note}")
    return Table("table-b3", "Per-class IoU of SegNet and ENet", "Table B.3",
                 f"stage evaluate → {SEGMENTATION_METRICS} (models.<network>.without_threshold.iou)",
                 tuple(columns), rows, notes)


def weights_file_cells(pretrained: dict | None) -> list[Cell]:
    """The file a network started from, its sha256 and what it was converted from (from scratch: None)."""
    if pretrained is None:
        return [label("none: from scratch"), label("—"), label("—")]
    converted = "; ".join(f"{entry['file']} (sha256 {entry['sha256']})" for entry in pretrained["converted_from"])
    return [label(pretrained["file"]), label(pretrained["sha256"]), label(converted or "—")]


def pretraining_cells(inputs: ReportInputs, pretrained: dict | None) -> list[Cell]:
    """What the pretrain stage trained a stand-in on and how well it scored there; dashes for any other file."""
    folder = None if pretrained is None else Path(pretrained["file"]).parent.as_posix()
    if folder not in inputs.pretraining:
        return [label("—"), label("—"), label("—")]
    summary, file = inputs.pretraining[folder], f"{folder}/summary.json"
    images = summary["images"]
    return [replace(label(f"{summary['task']} ({summary['num_classes']} classes; {images['train']} train + "
                          f"{images['val']} val photos, {images['terrain_val_left_out']} of the terrain val split "
                          "left out)"), note=file),
            replace(ours(summary, file, "val_mean_iou"),
                    note=f"epoch {summary['epoch']} ({summary['checkpoint_rule']})"),
            ours(summary, file, "val_pixel_accuracy")]


def initial_weights(inputs: ReportInputs) -> Table:
    """App. C.1: the weights file each trained network started from, by name and sha256, and for the
    pretrain stage's stand-ins the source task they learnt."""
    rows = []
    for network in inputs.networks:
        pretrained = inputs.segmentation_summaries[network]["pretrained"]
        rows.append([label(thesis.NETWORK_TITLES.get(network, network)), *weights_file_cells(pretrained),
                     *pretraining_cells(inputs, pretrained)])
    return Table("initial-weights", "Initial weights of the trained networks", "App. C.1",
                 f"stage train_segmentation → {SEGMENTATION_MODELS}/<network>/summary.json (pretrained); stage "
                 f"pretrain → {PRETRAINED_MODELS}/<task>/<network>/summary.json",
                 ("network", "weights file", "sha256", "converted from", "source task (stage pretrain)",
                  "source val mean IoU", "source val pixel accuracy"), rows,
                 ["The study fine-tunes each network from its published Caffe weights, SegNet from Cityscapes' "
                  "(segmentation_training.pretrained.<network>; python -m src.models.caffe converts the files).",
                  "Without them, the pretrain stage's stand-ins (ours): each network trained on a labelling the raw "
                  "releases hold (scenes: ADE20K's classes; materials: OpenSurfaces' substances), scored on a "
                  "share of that task's photos held out (pretraining.val_fraction; docs/training.md, "
                  "\"Initial weights\")."])


def figure_c2(inputs: ReportInputs) -> Table:
    """Fig. C.2: the network fine-tuned from each weights file (stage compare_init), or what it needs."""
    comparison, rows = inputs.init_comparison, []
    for name in comparison["trained"]:
        summary, file = inputs.init_summaries[name], f"{INIT_MODELS}/{name}/summary.json"
        curve = inputs.init_curves[name]
        best = int(curve["val_mean_iou"].idxmax())
        kept = init_epoch(inputs, name)
        rows.append([label(name), *weights_file_cells(summary["pretrained"]),
                     replace(ours(summary, file, "val_mean_iou"), note=kept),
                     derived(float(curve["val_mean_iou"][best]), 4, f"epoch {int(curve['epoch'][best])} of "
                                                                     f"{INIT_MODELS}/{name}/history.tsv"),
                     replace(ours(summary, file, "val_class_average_accuracy"), note=kept),
                     init_over_seeds(comparison, name)])
    network = thesis.NETWORK_TITLES.get(comparison["network"], comparison["network"])
    notes = ["The thesis (App. C.1, Fig. C.2, curves without numbers): Cityscapes initialises SegNet better than "
             "SUN RGB-D, an indoor dataset less related to terrain."]
    stand_ins = [f"{stand_in} for {study}" for study, stand_in in thesis.INIT_STAND_INS.items()
                 if stand_in in comparison["trained"] and study not in comparison["trained"]]
    if stand_ins:
        notes.append("Ours: the study's files are not given, so the pretrain stage's source tasks stand in ("
                     + ", ".join(stand_ins) + "): SegNet trained on the raw releases' own labels, the terrain val "
                     "split's photos left out (models/pretrained/<task>/segnet/summary.json). Both tasks label the "
                     "photos the terrain train split comes from, and scenes holds the very ADE20K classes the "
                     "terrain mapping merges: its lead over materials says how close a source task is to the "
                     "target, not what Cityscapes' street scenes would bring.")
    if rows:
        notes.append("Every training here runs at the experiments' sizes (experiments.segmentation), as every "
                     "experiment point. The curves and the first columns are seed 0's training, scored at the epoch "
                     "its checkpoint rule kept (each cell names it; the best epoch's column is the highest point of "
                     f"its curve, which that rule need not pick). Over the seeds: {init_spread(comparison)}")
    else:
        given = ", ".join(comparison["given"]) or "none"
        notes.append(f"Not run: it needs two or more weights files (given: {given}). Set "
                     + " ".join(f"init_comparison.weights.{name}=PATH" for name in comparison["not_given"])
                     + " (python -m src.models.caffe converts the study's Caffe files), then dvc repro.")
    return Table("figure-c2", f"{network} fine-tuned from different initial weights (validation set)", "Fig. C.2",
                 f"stage compare_init → {INIT_COMPARISON}, {INIT_MODELS}/<name>/summary.json, history.tsv",
                 ("initial weights", "weights file", "sha256", "converted from", "mean IoU, kept epoch",
                  "mean IoU, best epoch", "class-average accuracy, kept epoch", "mean IoU over the seeds"), rows,
                 [*notes, *stale_rules(inputs, "init")])


def init_pair(comparison: dict) -> tuple[str, str]:
    """The two trainings Fig. C.2's claim compares: Cityscapes' and SUN RGB-D's, each its file or its stand-in
    (init_arm, as the conclusions table pairs them), else the first two trained."""
    pair = tuple(init_arm(comparison, name) for name in ("cityscapes", "sun_rgbd"))
    trained = comparison["trained"]
    return pair if pair[0] != pair[1] and set(pair) <= set(trained) else tuple(trained[:2])


def init_spread(comparison: dict) -> str:
    """The mean IoU difference of init_pair over the seeds, with its t-test (src/statistics.py)."""
    first, second = init_pair(comparison)
    compared = compare(init_seed_values(comparison, first), init_seed_values(comparison, second))
    if compared.difference is None:
        return f"{first} − {second}: not measured."
    difference = f"{first} − {second} = {format_number(compared.difference, signed=True)} mean IoU"
    if compared.p is None:
        return f"{difference}, {compared.reason}."
    shown = format_p(compared.p)
    return (f"{difference}, {compared.test} p {shown if shown.startswith('<') else '= ' + shown} (unadjusted; the "
            "conclusions table adjusts it).")


def class_weights(inputs: ReportInputs) -> Table:
    """App. C.3: the median-frequency weights of the training split, with its pixel counts."""
    stats, rows = inputs.terrain_stats, []
    counts = stats["pixel_counts"]["train"]
    weights = stats.get("class_weights") or {}
    for name in ordered(counts, TERRAIN_LABELS):
        weight = (ours(stats, TERRAIN_STATS, f"class_weights.{name}") if name in weights
                  else Cell("ignored", note="label 6: not in the loss"))
        rows.append([label(thesis.CLASS_TITLES.get(name, name)),
                     ours(stats, TERRAIN_STATS, f"pixel_counts.train.{name}", digits=0),
                     ours(stats, TERRAIN_STATS, f"pixel_counts.val.{name}", digits=0)
                     if name in stats["pixel_counts"]["val"] else not_measured(), weight])
    return Table("class-weights", "Class pixel counts and median-frequency weights", "Fig. D.1, App. C.3",
                 f"stage build_terrain → {TERRAIN_STATS} (pixel_counts, class_weights)",
                 ("class", "train pixels", "val pixels", "weight (train)"), rows,
                 ["weight(i) = median(freq) / freq(i) over the labelled training pixels; the thesis gives no "
                  "numbers for its own dataset (Fig. D.1 is a bar chart)."])


def thesis_terrain_split() -> dict[str, ThesisValue]:
    """The thesis's terrain images per split: 65 % / 35 % of 1380 (Sec. IV-A.1), 897 / 483."""
    total = thesis.TERRAIN_IMAGES.value
    train = round(total * thesis.TERRAIN_TRAIN_FRACTION)
    return {"train": ThesisValue(train, f"{thesis.TERRAIN_IMAGES.reference}: 65 % of {total:g}"),
            "val": ThesisValue(total - train, f"{thesis.TERRAIN_IMAGES.reference}: 35 % of {total:g}")}


def datasets(inputs: ReportInputs) -> Table:
    """Sec. IV-A: the sizes of the two datasets, the thesis's beside ours."""
    stats, roughness = inputs.terrain_stats, inputs.roughness
    split = thesis_terrain_split()
    size = stats.get("size") or {}
    rows = [
        *([label(f"terrain images, {name}"), thesis_cell(split[name]),
           ours(stats, TERRAIN_STATS, f"images.{name}", digits=0)] for name in ("train", "val")),
        [label("terrain image size (height x width)"), Cell("256x512", "thesis", note="Sec. IV-A.1"),
         Cell(f"{size.get('height', '?')}x{size.get('width', '?')}", "ours")],
        [label('ADE20K "path" labelled as'), Cell(thesis.ADE_PATH_LABEL, "thesis", note=thesis.ADE_PATH_REFERENCE),
         Cell(stats["path_class"], "ours", note=f"terrain.path_class, {TERRAIN_STATS} (path_class)")],
        [label("roughness patches, val"), thesis_cell(thesis.ROUGHNESS_PATCHES["val"]),
         ours(roughness, ROUGHNESS_METRICS, "val_patches", digits=0)],
        [label("roughness valid pixels, val"), Cell("not given", "thesis"),
         ours(roughness, ROUGHNESS_METRICS, "valid_pixels", digits=0)],
        [label("segmentation val images evaluated"), Cell("not given", "thesis"),
         ours(inputs.segmentation, SEGMENTATION_METRICS, "val_images", digits=0)],
    ]
    return Table("datasets", "Datasets", "Sec. IV-A",
                 f"stage build_terrain → {TERRAIN_STATS}; stage evaluate → {ROUGHNESS_METRICS}, "
                 f"{SEGMENTATION_METRICS}", ("what", "thesis", "ours"), rows,
                 ["The thesis used the real ADE20K / OpenSurfaces / GeoMat; the embedded default synthesizes data "
                  "in the same formats, so the sizes (and every number below) differ by design."])


def selection_count_rows(stats: dict) -> list[list[Cell]]:
    """The selection table's image rows: in all (the thesis's 1380), per source, per split (897 / 483)."""
    by_source = stats["selection"]["by_source"]
    sources = ordered(by_source, ("ade20k", "opensurfaces"))
    split = thesis_terrain_split()
    total = [derived(sum(by_source[source][column] for source in sources), 0, "sum over the sources")
             for column in ("candidates", "selected")]
    rows = [[label("images, in all"), thesis_cell(thesis.TERRAIN_IMAGES), *total]]
    rows += [[label(f"images, {source}"), Cell("not given", "thesis"),
              *(ours(stats, TERRAIN_STATS, f"selection.by_source.{source}.{column}", digits=0)
                for column in ("candidates", "selected"))] for source in sources]
    rows += [[label(f"images, {name}"), thesis_cell(split[name]), not_measured("split after the selection"),
              ours(stats, TERRAIN_STATS, f"images.{name}", digits=0)] for name in ("train", "val")]
    return rows


def selection(inputs: ReportInputs) -> Table:
    """Sec. IV-A.1, App. D.1: the dataset selection, its images and class shares before and after."""
    stats = inputs.terrain_stats
    chosen = stats["selection"]
    rows = selection_count_rows(stats)
    fig_d1 = Cell("not given", "thesis", note="Fig. D.1 is a bar chart")
    rows += [[label(f"share of terrain pixels: {thesis.CLASS_TITLES.get(name, name)}"), fig_d1,
              *(ours(stats, TERRAIN_STATS, f"selection.class_shares.{column}.{name}", digits=3)
                for column in ("candidates", "selected"))]
             for name in ordered(chosen["class_shares"]["selected"], TERRAIN_CLASSES)]
    rows.append([label("imbalance (squared distance to equal shares)"), Cell("not given", "thesis"),
                 *(ours(stats, TERRAIN_STATS, f"selection.imbalance.{column}")
                   for column in ("candidates", "selected"))])
    target = "every candidate" if chosen["images"] is None else f"{chosen['images']} images"
    sources = "; ".join(f"{source}: {', '.join(classes)}" for source, classes in chosen["sources"].items())
    return Table("terrain-selection", "Terrain dataset selection: images and class shares", "Sec. IV-A.1, App. D.1",
                 f"stage build_terrain → {TERRAIN_STATS} (selection, images)",
                 ("what", "thesis", "candidates", "selected"), rows,
                 [f"Candidates: images with at least {stats['min_terrain_fraction']:g} of their pixels terrain. "
                  f"Selected: {target}, rule {chosen['balance']} (src/data/selection.py). Classes each source labels "
                  f"(the others unlabelled): {sources}.", f"Thesis: {thesis.TERRAIN_SELECTION}."])


# --------------------------------------------------------------------------------------- roughness

def roughness_row_title(inputs: ReportInputs, name: str) -> tuple[str, str]:
    entry = inputs.roughness["models"].get(name)
    optimizer, loss = (entry["optimizer"], entry["loss"]) if entry else name.split("-", 1)
    return thesis.OPTIMIZER_TITLES.get(optimizer, optimizer), thesis.LOSS_TITLES.get(loss, loss)


def table_b4(inputs: ReportInputs) -> Table:
    """Table B.4: validation RMSE / RMSLE (cm) of the optimizer x loss grid, with the mean baseline."""
    metrics, selected = inputs.roughness, inputs.roughness["selected"]
    rows = []
    for name in ordered(set(metrics["models"]) | set(thesis.ROUGHNESS_ERRORS), inputs.roughness_models):
        optimizer, loss = roughness_row_title(inputs, name)
        marks = [text for text, yes in (("selected: deployed by export_model", name == selected),
                                        ("the thesis's best", name == thesis.THESIS_SELECTED_ROUGHNESS)) if yes]
        row = [label(optimizer), label(loss, "; ".join(marks))]
        for key in ("rmse", "rmsle"):
            quoted = thesis.ROUGHNESS_ERRORS.get(name, {}).get(key, ThesisValue(None, "not in Table B.4"))
            cell = (ours(metrics, ROUGHNESS_METRICS, f"models.{name}.{key}") if name in metrics["models"]
                    else not_measured("not trained"))
            row += [thesis_cell(quoted), cell, difference(cell.value, quoted.value, on_real_data(inputs)),
                    over_seeds(inputs, "roughness_grid", dict(zip(("optimizer", "loss"), name.split("-"), strict=True)),
                               f"val_{key}")]
        rows.append([*row, label(roughness_epoch(inputs, name)) if name in inputs.roughness_summaries
                     else label("—")])
    baseline = [label("mean baseline"), label(f"predict {format_number(metrics['baseline']['mean_cm'])} cm",
                                              "the training mean everywhere")]
    for key in ("rmse", "rmsle"):
        baseline += [Cell("not reported", "thesis", note="Table B.4 has no baseline"),
                     ours(metrics, ROUGHNESS_METRICS, f"baseline.{key}"), difference(None, None, on_real_data(inputs)),
                     Cell(NOT_COMPARABLE, "ours", note="the same data: the same baseline")]
    rows.append([*baseline, label("— (not trained)")])
    return Table("table-b4", "Roughness: RMSE / RMSLE of optimizer x loss (validation, cm)", "Table B.4",
                 f"stage evaluate → {ROUGHNESS_METRICS} (models.<optimizer>-<loss>, baseline)",
                 ("optimizer", "loss", "RMSE: thesis", "RMSE: ours", "RMSE: ours − thesis", "RMSE: ours over the seeds",
                  "RMSLE: thesis", "RMSLE: ours", "RMSLE: ours − thesis", "RMSLE: ours over the seeds",
                  "weights scored: the epoch kept"), rows,
                 [f"Selected by the params optimizer and loss (what stage export_model deploys): {selected}. A branch "
                  "worse than the mean baseline has learnt nothing useful.",
                  f"Stage evaluate scores the weights each branch's training kept ({ROUGHNESS_MODELS}/<optimizer>-"
                  "<loss>/summary.json; the last column).", seeds_note(inputs, "roughness_grid"),
                  *comparability_notes(inputs), *stale_rules(inputs, "roughness")])


def table_i(inputs: ReportInputs) -> Table:
    """Table I: prior work [24] quoted; ours = Table B.4's SGD rows."""
    rows = []
    for entry in thesis.PRIOR_WORK:
        rows.append([label(entry["architecture"]), label(entry["optimizer"]), label(entry["loss"]),
                     thesis_cell(entry["rmse"], "quoted"), Cell(NOT_COMPARABLE, "ours"),
                     thesis_cell(entry["rmsle"], "quoted"), Cell(NOT_COMPARABLE, "ours"),
                     label("quoted, not rerun")])
    for name in thesis.TABLE_I_OURS:
        optimizer, loss = roughness_row_title(inputs, name)
        kept = roughness_epoch(inputs, name) if name in inputs.roughness_summaries else ""
        row = [label("Ours (SegNet + roughness branch)", kept), label(optimizer), label(loss)]
        for key in ("rmse", "rmsle"):
            quoted = thesis.ROUGHNESS_ERRORS[name][key]
            row += [thesis_cell(ThesisValue(quoted.value, "Table I", quoted.printed)),
                    ours(inputs.roughness, ROUGHNESS_METRICS, f"models.{name}.{key}")
                    if name in inputs.roughness["models"] else not_measured("not trained")]
        rows.append([*row, label("measured here")])
    return Table("table-i", "Comparison with prior work", "Table I",
                 f"thesis (prior work [24], quoted); stage evaluate → {ROUGHNESS_METRICS} (models.sgd-*)",
                 ("architecture", "optimizer", "loss", "RMSE: thesis", "RMSE: ours", "RMSLE: thesis", "RMSLE: ours",
                  "status"), rows,
                 ["The prior-work rows are quoted from the thesis and were not rerun; their roughness measure comes "
                  "from IMU accelerations, not from depth, so their RMSE is not on the same scale."])


def roughness_range(inputs: ReportInputs) -> Table:
    """Sec. IV-B.2: the ground-truth range and the (under-estimated) predicted range, cm."""
    metrics, selected = inputs.roughness, inputs.roughness["selected"]
    rows = []
    for title, quoted, prefix in (("ground truth", thesis.GROUND_TRUTH_RANGE_CM, "ground_truth_range_cm"),
                                  (f"predicted ({selected})", thesis.PREDICTED_RANGE_CM,
                                   f"models.{selected}.predicted_range_cm")):
        for bound, value in zip(("min", "max"), quoted, strict=True):
            cell = ours(metrics, ROUGHNESS_METRICS, f"{prefix}.{bound}")
            rows.append([label(f"{title}, {bound}"), thesis_cell(value), cell,
                         difference(cell.value, value.value, on_real_data(inputs))])
    return Table("roughness-range", "Roughness range: ground truth vs prediction (validation, cm)", "Sec. IV-B.2",
                 f"stage evaluate → {ROUGHNESS_METRICS} (ground_truth_range_cm, models.{selected}.predicted_range_cm)",
                 ("what", "thesis", "ours", "ours − thesis"), rows,
                 ["The thesis's model under-estimates: 0–3.7 cm in the ground truth, 0.05–1.4 cm predicted.",
                  *comparability_notes(inputs)])


# ------------------------------------------------------------------------------------------ timing

def timing_record(timing: dict, model: str, size: str, paths: tuple[str, ...]) -> int | None:
    """The index in timing.json's records of `model` at `size`, by the first of `paths` measured."""
    records = timing["records"]
    for path in paths:
        for index, record in enumerate(records):
            if (record["model"], record["size"], record["path"]) == (model, size, path):
                return index
    return None


def device_statement(timing: dict) -> str:
    threads = timing.get("threads")
    where = f"{timing['device']}" + (f", {threads} threads" if threads else "") + (
        f", torch {timing['torch']}" if timing.get("torch") else "")
    return (f"Thesis: {thesis.THESIS_DEVICE}. Ours: {where}. Not a like-for-like comparison (another device and "
            "framework), so no difference is given; the ratios between networks are comparable.")


def timing_cells(timing: dict, index: int | None, size: str) -> tuple[Cell, Cell, Cell]:
    if index is None:
        missing = not_measured(f"not measured at {size}")
        return missing, missing, Cell(NOT_COMPARABLE)
    return (ours(timing, TIMING, f"records.{index}.ms_median", digits=2),
            ours(timing, TIMING, f"records.{index}.fps", digits=2), label(timing["records"][index]["path"]))


def measured_sizes(timing: dict) -> str:
    return ", ".join(sorted({record["size"] for record in timing["records"]})) or "none"


def table_b1(inputs: ReportInputs) -> Table:
    """Table B.1: inference time at 256x512 (thesis: GPU; ours: this device), BN merged where measured."""
    timing, size = inputs.timing, thesis.INFERENCE_SIZE
    medians = {model: (timing["records"][index]["ms_median"] if index is not None else None)
               for model in thesis.INFERENCE
               for index in [timing_record(timing, model, size, ("folded", "eager"))]}
    rows = []
    for model, quoted in thesis.INFERENCE.items():
        index = timing_record(timing, model, size, ("folded", "eager"))
        milliseconds, fps, path = timing_cells(timing, index, size)
        thesis_ratio = quoted["ms"].value / thesis.INFERENCE["segnet"]["ms"].value
        our_ratio = (medians[model] / medians["segnet"] if medians[model] is not None and medians["segnet"]
                     else None)
        rows.append([label(thesis.NETWORK_TITLES[model]), thesis_cell(quoted["ms"]), thesis_cell(quoted["fps"]),
                     derived(thesis_ratio, 2, "thesis ms ÷ thesis SegNet ms"), milliseconds, fps,
                     derived(our_ratio, 2, "our ms ÷ our SegNet ms"), path])
    notes = [device_statement(timing), "Ours: the median of the runs, with BN merged (folded) where measured, as "
             "the thesis's times are after the merge (Sec. IV-B.1, App. A)."]
    if not any(record["size"] == size for record in timing["records"]):
        notes.append(f"The benchmark of this profile measured no {size} input (measured: {measured_sizes(timing)}); "
                     "see the table of all records below.")
    return Table("table-b1", f"Inference time at {size} (batch 1)", "Table B.1",
                 f"stage benchmark → {TIMING} (records, size {size})",
                 ("network", "thesis ms (GPU)", "thesis fps", "thesis ÷ SegNet", f"ours ms ({timing['device']})",
                  "ours fps", "ours ÷ SegNet", "path"), rows, notes)


def table_a1(inputs: ReportInputs) -> Table:
    """Table A.1: SegNet before / after merging BN into the convolutions, and the ratio."""
    timing, size = inputs.timing, thesis.INFERENCE_SIZE
    before, after = (timing_record(timing, "segnet", size, (path,)) for path in ("eager", "folded"))
    before_cell, after_cell = (ours(timing, TIMING, f"records.{index}.ms_median", digits=2) if index is not None
                               else not_measured(f"not measured at {size}") for index in (before, after))
    quoted = thesis.BATCHNORM_MERGE
    if after is not None and "speedup_vs_eager" in timing["records"][after]:
        our_ratio = ours(timing, TIMING, f"records.{after}.speedup_vs_eager", digits=3)
    else:   # no speed-up recorded: the ratio of the medians
        our_ratio = derived(before_cell.value / after_cell.value if before_cell.value is not None and after_cell.value
                            else None, 3, "our before ÷ after")
    rows = [[label("before merge (eager)"), thesis_cell(quoted["before"]), before_cell],
            [label("after merge (folded)"), thesis_cell(quoted["after"]), after_cell],
            [label("speed-up (before ÷ after)"), derived(quoted["before"].value / quoted["after"].value, 3,
                                                         "thesis before ÷ after"), our_ratio]]
    if after is not None and "max_abs_diff_vs_eager" in timing["records"][after]:
        rows.append([label("max |folded − eager| output"), Cell("not given", "thesis"),
                     ours(timing, TIMING, f"records.{after}.max_abs_diff_vs_eager", digits=2, scientific=True)])
    return Table("table-a1", f"SegNet inference time before and after merging batch normalization ({size}, ms)",
                 "Table A.1", f"stage benchmark → {TIMING} (records: segnet, {size}, eager / folded)",
                 ("SegNet", "thesis (GPU)", f"ours ({timing['device']})"), rows,
                 [device_statement(timing), "Our speed-up: the median over rounds of eager ÷ folded, the two timed in "
                  "turn (src.inference.timing.time_interleaved), so a slow spell of the machine hits both alike."])


def section_vb(inputs: ReportInputs) -> Table:
    """Sec. V-B: the full model (segmentation + roughness) at 256x512 and at the robot's 192x384 crop."""
    timing, rows = inputs.timing, []
    for size in (thesis.INFERENCE_SIZE, thesis.ROBOT_CROP_SIZE):
        index = timing_record(timing, "segnet_roughness", size, ("folded", "eager"))
        milliseconds, fps, path = timing_cells(timing, index, size)
        title = "full model" + (" (the robot's bottom crop)" if size == thesis.ROBOT_CROP_SIZE else "")
        rows.append([label(title), label(size), thesis_cell(thesis.FULL_MODEL[size]), milliseconds, fps, path])
    size = thesis.INFERENCE_SIZE
    full, segnet = (timing_record(timing, model, size, ("folded", "eager")) for model in ("segnet_roughness", "segnet"))
    overhead = (timing["records"][full]["ms_median"] - timing["records"][segnet]["ms_median"]
                if full is not None and segnet is not None else None)
    rows.append([label("roughness branch (full − SegNet)"), label(size),
                 derived(thesis.FULL_MODEL[size].value - thesis.INFERENCE["segnet"]["ms"].value, 2,
                         "Sec. V-B 30.59 − Table B.1 18.54"),
                 derived(overhead, 2, "our full model ms − our SegNet ms"), Cell(NOT_COMPARABLE), Cell(NOT_COMPARABLE)])
    return Table("section-vb", "Full model time: segmentation + roughness", "Sec. V-B",
                 f"stage benchmark → {TIMING} (records: segnet_roughness)",
                 ("model", "input", "thesis ms (GPU)", f"ours ms ({timing['device']})", "ours fps", "path"), rows,
                 [device_statement(timing), "On the robot the input is the bottom 192x384 crop of the 256x512 image; "
                  "the thesis gives no time for it."])


def timing_records(inputs: ReportInputs) -> Table:
    """Every record of timing.json (all models, sizes and paths)."""
    timing, rows = inputs.timing, []
    for index, record in enumerate(timing["records"]):
        rows.append([label(record["model"]), label(record["size"]), label(record["path"]),
                     *(ours(timing, TIMING, f"records.{index}.{key}", digits=2)
                       for key in ("ms_median", "ms_min", "ms_max", "fps")),
                     ours(timing, TIMING, f"records.{index}.gflops", digits=2) if "gflops" in record
                     else not_measured(),
                     ours(timing, TIMING, f"records.{index}.params", digits=0) if "params" in record
                     else not_measured()])
    note = timing.get("note")
    return Table("timing-records", "All timing records", "Table B.1, Table A.1, Sec. V-B",
                 f"stage benchmark → {TIMING} (records)",
                 ("model", "size", "path", "ms median", "ms min", "ms max", "fps", "GFLOPs", "parameters"), rows,
                 [f"{device_statement(timing)} Warm-up runs: {timing.get('warmup', '?')}, timed runs: "
                  f"{timing.get('runs', '?')}, width: {timing.get('width', '?')}.", *([str(note)] if note else [])])


def table_b2() -> Table:
    """Table B.2: public-benchmark mean IoU from the networks' papers (quoted, not rerun)."""
    rows = [[label(thesis.NETWORK_TITLES[model]), *(thesis_cell(value, "quoted") for value in values),
             label("quoted, not rerun")] for model, values in thesis.PUBLIC_BENCHMARK_MEAN_IOU.items()]
    return Table("table-b2", "Mean IoU on public benchmarks", "Table B.2", "thesis (quoted; nothing measured here)",
                 ("network", *thesis.PUBLIC_BENCHMARKS, "status"), rows)


# ------------------------------------------------------------------------------------------- sweeps

SWEEP_GOALS = (("val_mean_iou", "max"), ("val_rmse", "min"))


def finite(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


def sweep_rows(sweep: Sweep, report_dir: Path) -> list[list[Cell]]:
    frame = sweep.frame
    failed = int(frame["error"].notna().sum()) if "error" in frame else 0
    link = (Cell("results.html", href=Path(os.path.relpath(sweep.html, report_dir.resolve())).as_posix())
            if sweep.html else Cell("no results.html"))
    head = [Cell(sweep.name, note=sweep.csv), Cell(format_number(len(frame), 0), "ours", value=len(frame), digits=0),
            Cell(format_number(failed, 0), "ours", value=failed, digits=0)]
    rows = []
    for metric, goal in SWEEP_GOALS:
        if metric not in frame or not frame[metric].map(finite).any():
            continue
        values = frame[metric].where(frame[metric].map(finite))
        best = values.idxmax() if goal == "max" else values.idxmin()
        job = frame.loc[best, "job"]
        settings = ", ".join(f"{key}={frame.loc[best, key]}" for key in sweep.swept) or "—"
        value = float(frame.loc[best, metric])
        rows.append([*head, label(f"{metric} ({goal})"),
                     Cell(format_number(value, 4), "ours", f"{sweep.csv}#job={job}:{metric}", value, 4),
                     label(job), label(settings), link])
    return rows or [[*head, label("no finite metric"), Cell(NOT_COMPARABLE), label("—"), label("—"), link]]


def sweeps_table(inputs: ReportInputs, report_dir: Path) -> Table:
    rows = [row for sweep in inputs.sweeps for row in sweep_rows(sweep, report_dir)]
    sweeps_dir = inputs.params.report.sweeps_dir
    return Table("sweeps", "Sweeps by hand", "any ablation (the study's experiments are in their own section)",
                 f"python -m src.sweep → {sweeps_dir}/<name>/results.csv",
                 ("sweep", "jobs", "failed", "best by", "best value", "job", "settings", "table"), rows,
                 ["Each job's scores are those of the epoch its trainings' checkpoint rule kept (<training>."
                  "checkpoint_rule: params.yaml's, unless the job sets it)."] if rows
                 else [f"no sweeps run (no {sweeps_dir}/<name>/results.csv)"])


def all_tables(inputs: ReportInputs, report_dir: Path) -> dict[str, Table]:
    """Every table of the report, by key, in the order of the report; `report_dir`: where the page goes
    (the sweep tables are linked relative to it)."""
    tables = [datasets(inputs), selection(inputs), class_weights(inputs), figure_2(inputs), table_b3(inputs),
              camera_split(inputs), initial_weights(inputs), figure_c2(inputs),
              table_b4(inputs), table_i(inputs), roughness_range(inputs), table_b1(inputs), table_a1(inputs),
              section_vb(inputs), timing_records(inputs), *robot_tables(inputs), table_b2(),
              sweeps_table(inputs, report_dir)]
    return {table.key: table for table in tables}
