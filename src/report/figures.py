"""The study's figures, redrawn from what the stages wrote, as inline PNG (data: URIs).

Matplotlib through its object API (no pyplot state) on the Agg canvas, fixed sizes, dpi and fonts,
and PNG metadata without the Software stamp, so equal inputs give equal bytes."""

from __future__ import annotations

import base64
import io
from dataclasses import dataclass

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

from src.colours import CLASS_COLOURS, HEATMAP, overlay
from src.core.config.robot import STATES
from src.core.terrain_classes import TERRAIN_LABELS
from src.report import thesis
from src.report.epochs import rule_phrase
from src.report.inputs import (
    BENCHMARK_FILES,
    CONFUSION_MATRICES,
    ROUGHNESS_MODELS,
    ROUGHNESS_SAMPLES,
    SEGMENTATION_MODELS,
    SEGMENTATION_SAMPLES,
    TERRAIN_STATS,
    TRAVERSE_METRICS,
    ReportInputs,
    course_decisions,
    ordered,
)

DPI = 100
STYLE = {"font.family": "DejaVu Sans", "font.size": 9, "svg.hashsalt": "tsre-report", "path.simplify": True,
         "axes.prop_cycle": matplotlib.cycler(color=["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
                                                     "#8c564b", "#e377c2", "#7f7f7f"])}

# Fig. 3 colours: the six classes of Table D.1 and label 6 (unlabelled / irrelevant)


@dataclass(frozen=True)
class FigureImage:
    key: str
    title: str
    reference: str
    source: str
    caption: str
    data_uri: str
    alt: str


def png_data_uri(figure: Figure) -> str:
    FigureCanvasAgg(figure)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=DPI, metadata={"Software": None})
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode("ascii")


def new_figure(width: float, height: float) -> Figure:
    return Figure(figsize=(width, height), dpi=DPI, layout="constrained")


def class_legend(figure: Figure, columns: int = 7) -> None:
    handles = [Patch(facecolor=np.array(CLASS_COLOURS[name]) / 255, edgecolor="black", linewidth=0.5,
                     label=thesis.CLASS_TITLES[name]) for name in TERRAIN_LABELS]
    figure.legend(handles=handles, loc="outside lower center", ncols=columns, frameon=False)


# -------------------------------------------------------------------------------------- Fig. D.1

def class_pixel_counts(inputs: ReportInputs) -> FigureImage:
    """Fig. D.1: pixels per class in the training (and validation) split."""
    counts = inputs.terrain_stats["pixel_counts"]
    names = ordered(counts["train"], TERRAIN_LABELS)
    with matplotlib.rc_context(STYLE):
        figure = new_figure(7.5, 3.2)
        axes = figure.add_subplot()
        positions = np.arange(len(names))
        for offset, split in ((-0.2, "train"), (0.2, "val")):
            values = [counts.get(split, {}).get(name, 0) for name in names]
            axes.bar(positions + offset, values, width=0.4, label=split,
                     color=[np.array(CLASS_COLOURS.get(name, (90, 90, 90))) / 255 for name in names],
                     edgecolor="black", linewidth=0.5, alpha=1.0 if split == "train" else 0.5,
                     hatch=None if split == "train" else "//")
        axes.set_xticks(positions, [thesis.CLASS_TITLES.get(name, name) for name in names])
        axes.set_ylabel("pixels")
        axes.legend(title="split (val hatched)")
        axes.set_title("Pixel count per class")
        uri = png_data_uri(figure)
    return FigureImage("figure-d1", "Pixel count for each class", "Fig. D.1",
                       f"stage build_terrain → {TERRAIN_STATS} (pixel_counts)",
                       "Labelled pixels per class (solid: train, hatched: val); unlabelled pixels are ignored by "
                       "the loss.", uri, "bar chart of pixel counts per class")


# ---------------------------------------------------------------------------------------- Fig. 3

def draw_panel(axes, picture: np.ndarray, title: str | None, **imshow):
    """One picture of a figure grid: no ticks, pixels as they are, the column title on the first row."""
    shown = axes.imshow(picture, interpolation="nearest", **imshow)
    axes.set_xticks([])
    axes.set_yticks([])
    if title is not None:
        axes.set_title(title, parse_math=False)
    return shown


def segmentation_examples(inputs: ReportInputs) -> FigureImage:
    """Fig. 3: validation images, ground truth and each network's prediction, as overlays."""
    samples, networks = inputs.segmentation_samples, inputs.networks
    count = len(samples["names"])
    columns = ["image", "ground truth", *(thesis.NETWORK_TITLES.get(network, network) for network in networks)]
    height, width = samples["images"].shape[1:3]
    panel = 2.4
    with matplotlib.rc_context(STYLE):
        figure = new_figure(panel * len(columns), max(1, count) * panel * height / width + 0.9)
        grid = figure.subplots(max(1, count), len(columns), squeeze=False)
        for row in range(count):
            image = samples["images"][row]
            panels = [image, overlay(image, samples["truth"][row]),
                      *(overlay(image, samples[f"predicted_{network}"][row]) for network in networks)]
            for column, picture in enumerate(panels):
                draw_panel(grid[row][column], picture, columns[column] if row == 0 else None)
            grid[row][0].set_ylabel(f"#{row + 1}")   # the names are listed under the figure
        class_legend(figure)
        uri = png_data_uri(figure)
    threshold = inputs.segmentation["threshold"]
    return FigureImage("figure-3", "Segmentation results on the validation set", "Fig. 3",
                       f"stage evaluate → {SEGMENTATION_SAMPLES}",
                       f"Each row one validation image: the image, its ground truth and the predictions (with the "
                       f"confidence rule: max probability < {threshold:g} → unlabelled), as colour overlays.",
                       uri, "validation images with ground-truth and predicted labels")


# ---------------------------------------------------------------------------------------- Fig. 5

def roughness_examples(inputs: ReportInputs) -> FigureImage:
    """Fig. 5: roughness ground truth vs prediction, both on one colour scale."""
    samples, selected = inputs.roughness_samples, inputs.roughness["selected"]
    truth, valid = samples["truth"].astype(np.float64), samples["valid"].astype(bool)
    predicted = samples[f"predicted_{selected}"].astype(np.float64)
    count = len(samples["names"])
    shown = np.concatenate([truth[valid & np.isfinite(truth)], predicted[np.isfinite(predicted)]])
    top = float(shown.max()) if shown.size and shown.max() > 0 else 1.0
    colours = matplotlib.colormaps[HEATMAP].with_extremes(bad="#c8c8c8")
    with matplotlib.rc_context(STYLE):
        figure = new_figure(7.2, max(1, count) * 2.2 + 0.6)
        grid = figure.subplots(max(1, count), 3, squeeze=False)
        heat = None
        titles = ("image", "ground truth", f"prediction ({selected})")
        for row in range(count):
            mask = valid[row] & np.isfinite(truth[row])
            panels = [(samples["images"][row], None), (np.ma.masked_where(~mask, truth[row]), colours),
                      (np.ma.masked_where(~np.isfinite(predicted[row]), predicted[row]), colours)]
            for column, (picture, cmap) in enumerate(panels):
                scale = {} if cmap is None else {"cmap": cmap, "vmin": 0.0, "vmax": top}
                shown = draw_panel(grid[row][column], picture, titles[column] if row == 0 else None, **scale)
                if cmap is not None:
                    heat = shown
            grid[row][0].set_ylabel(f"#{row + 1}")
        if heat is not None:
            figure.colorbar(heat, ax=grid[:, 1:].ravel().tolist(), label="roughness (cm), one scale for all")
        uri = png_data_uri(figure)
    return FigureImage("figure-5", "Roughness estimation: ground truth vs prediction", "Fig. 5",
                       f"stage evaluate → {ROUGHNESS_SAMPLES} (truth, valid, predicted_{selected})",
                       f"Validation patches: the image, the ground-truth roughness and the prediction of {selected}, "
                       f"both heat maps on one colour scale (0 to {top:.2f} cm); grey = no valid depth.",
                       uri, "roughness heat maps, ground truth and prediction")


# --------------------------------------------------------------------- training curves, Fig. C.2

KEPT_MARKER = {"marker": "*", "markersize": 13, "markeredgecolor": "black", "markeredgewidth": 0.6, "linestyle": "none",
               "zorder": 5}
KEPT_LEGEND = "kept epoch (its weights are scored)"


def mark_kept_epoch(axes, curve, column: str, epoch: int, colour: str) -> None:
    """A star on `curve`'s `column` at the epoch whose weights the training kept (its summary.json)."""
    at_epoch = curve[curve["epoch"] == epoch]
    if len(at_epoch):
        axes.plot([epoch], [float(at_epoch[column].iloc[0])], color=colour, **KEPT_MARKER)


def legend_with_kept_epoch(axes, **options) -> None:
    """The axes' legend, with one grey star last for the kept epochs."""
    handles, labels = axes.get_legend_handles_labels()
    star = Line2D([], [], color="#bbbbbb", **KEPT_MARKER)
    axes.legend([*handles, star], [*labels, KEPT_LEGEND], **options)


def mean_iou_curves(curves: dict[str, object], kept: dict[str, int]) -> str:
    """Validation mean IoU per epoch of each titled curve (dashed: with the confidence rule), a star at
    the epoch each training kept (`kept`: title -> epoch), as a PNG URI."""
    with matplotlib.rc_context(STYLE):
        figure = new_figure(6.5, 3.2)
        axes = figure.add_subplot()
        for title, curve in curves.items():
            line, = axes.plot(curve["epoch"], curve["val_mean_iou"], marker="o", markersize=3, label=title)
            axes.plot(curve["epoch"], curve["val_mean_iou_thresholded"], linestyle="--", color=line.get_color(),
                      label=f"{title}, confidence rule")
            if title in kept:
                mark_kept_epoch(axes, curve, "val_mean_iou", kept[title], line.get_color())
        axes.set_xlabel("epoch")
        axes.xaxis.set_major_locator(MaxNLocator(integer=True))
        axes.set_ylabel("validation mean IoU")
        axes.grid(alpha=0.3)
        legend_with_kept_epoch(axes)
        return png_data_uri(figure)


def kept_caption(summaries: dict[str, dict], training: str) -> str:
    """The stars of a curve figure: the epoch each training kept, by which rule, at which schedule."""
    rules = sorted({summary["checkpoint_rule"] for summary in summaries.values()})
    schedules = sorted({summary["lr_schedule"] for summary in summaries.values()})
    epochs = ", ".join(f"{name} {int(summary['epoch'])}" for name, summary in summaries.items())
    return (f"Star: the epoch whose weights the training kept and the tables score ({epochs}): "
            f"{'; '.join(rule_phrase(rule, training) for rule in rules)}; lr_schedule: {', '.join(schedules)}.")


def segmentation_curves(inputs: ReportInputs) -> FigureImage:
    """The training curves behind Fig. 2: validation mean IoU per epoch of both networks, the kept epochs starred."""
    titles = {network: thesis.NETWORK_TITLES.get(network, network) for network in inputs.segmentation_curves}
    uri = mean_iou_curves({titles[network]: curve for network, curve in inputs.segmentation_curves.items()},
                          {titles[network]: int(summary["epoch"])
                           for network, summary in inputs.segmentation_summaries.items() if network in titles})
    summaries = {titles.get(network, network): summary for network, summary in inputs.segmentation_summaries.items()}
    return FigureImage("curves-networks", "SegNet vs ENet validation curves", "Fig. 2 (its training curves)",
                       f"stage train_segmentation → {SEGMENTATION_MODELS}/<network>/history.tsv, summary.json (epoch)",
                       "Validation mean IoU after each epoch (dashed: with the confidence rule). "
                       f"{kept_caption(summaries, 'segmentation')} The thesis has no "
                       "such figure; its Fig. B.4 compares two learning rates of SegNet: python -m src.sweep "
                       "+experiment=segmentation_lr.",
                       uri, "validation mean IoU per epoch")


def roughness_curves(inputs: ReportInputs) -> FigureImage:
    """The training curves behind Table B.4: validation RMSE per epoch of the optimizer x loss grid."""
    names = list(inputs.roughness_curves)
    baselines = sorted({round(float(inputs.roughness_summaries[name]["mean_baseline"]["val_rmse"]), 6)
                        for name in names})
    with matplotlib.rc_context(STYLE):
        figure = new_figure(6.5, 3.4)
        axes = figure.add_subplot()
        for name in names:
            curve = inputs.roughness_curves[name]
            line, = axes.plot(curve["epoch"], curve["val_rmse"], marker="o", markersize=3, label=name)
            mark_kept_epoch(axes, curve, "val_rmse", int(inputs.roughness_summaries[name]["epoch"]), line.get_color())
        for baseline in baselines:
            axes.axhline(baseline, color="black", linestyle=":", linewidth=1.2,
                         label=f"mean baseline {baseline:.4f}" if baseline == baselines[0] else None)
        axes.set_xlabel("epoch")
        axes.xaxis.set_major_locator(MaxNLocator(integer=True))
        axes.set_ylabel("validation RMSE (cm)")
        axes.grid(alpha=0.3)
        legend_with_kept_epoch(axes, fontsize=7, ncols=2)
        uri = png_data_uri(figure)
    return FigureImage("curves-roughness-grid", "Optimizer x loss validation curves", "Table B.4 (its training curves)",
                       f"stage train_roughness → {ROUGHNESS_MODELS}/<optimizer>-<loss>/history.tsv, summary.json "
                       "(epoch, mean_baseline)",
                       "Validation RMSE after each epoch for every optimizer x loss; dotted: predicting the training "
                       f"mean. {kept_caption(inputs.roughness_summaries, 'roughness')} "
                       "The thesis has no such figure; its Fig. B.6 compares the branch with and without its "
                       "skip connection: python -m src.sweep +experiment=skip.", uri,
                       "validation RMSE per epoch")


# ---------------------------------------------------------------------------------- confusion

def confusion_figure(inputs: ReportInputs, network: str) -> FigureImage:
    """Row-normalised confusion matrices of one network, without and with the confidence rule."""
    confusion = inputs.confusion
    classes, columns = confusion["classes"], confusion["columns"]
    variants = (("without_threshold", "without the confidence rule"), ("with_threshold", "with the confidence rule"))
    cmap = ListedColormap(matplotlib.colormaps["Blues"](np.linspace(0.02, 0.9, 256)))
    with matplotlib.rc_context(STYLE):
        figure = new_figure(11, 4.6)
        grid = figure.subplots(1, 2, squeeze=False)[0]
        for axes, (variant, title) in zip(grid, variants, strict=True):
            counts = np.array(confusion["models"][network][variant], dtype=np.float64)
            totals = counts.sum(axis=1, keepdims=True)
            share = np.divide(counts, totals, out=np.zeros_like(counts), where=totals > 0)
            axes.imshow(share, cmap=cmap, vmin=0, vmax=1, interpolation="nearest")
            for row in range(share.shape[0]):
                for column in range(share.shape[1]):
                    axes.text(column, row, f"{share[row, column]:.2f}\n{int(counts[row, column])}", ha="center",
                              va="center", fontsize=6.5, color="white" if share[row, column] > 0.55 else "black",
                              parse_math=False)
            axes.set_xticks(range(len(columns)), [thesis.CLASS_TITLES.get(str(name), str(name)) for name in columns],
                            rotation=35, ha="right")
            axes.set_yticks(range(len(classes)), [thesis.CLASS_TITLES.get(str(name), str(name)) for name in classes])
            axes.set_xlabel("predicted")
            axes.set_ylabel("true")
            axes.set_title(title)
        uri = png_data_uri(figure)
    name = thesis.NETWORK_TITLES.get(network, network)
    return FigureImage(f"confusion-{network}", f"Confusion matrix, {name}", "App. D.3.1 (basis of Fig. 2, Table B.3)",
                       f"stage evaluate → {CONFUSION_MATRICES} (models.{network})",
                       "Rows: true class, normalised to 1 (each cell: share, then the pixel count); the last column "
                       "counts pixels the confidence rule made unlabelled.", uri, f"confusion matrices of {name}")


# ------------------------------------------------------------------------------------ Figs. 9/10

TERRAIN_SHADES = {"rough": "#f4c7c3", "deformable": "#cfe8c6"}


def terrain_runs(truths: list[str]) -> list[tuple[str, int, int]]:
    """(terrain, first frame, frame after the last) of each run of equal ground truth."""
    runs, start = [], 0
    for index in range(1, len(truths) + 1):
        if index == len(truths) or truths[index] != truths[start]:
            runs.append((truths[start], start, index))
            start = index
    return runs


def traverse_timeline(inputs: ReportInputs, course: str, key: str) -> FigureImage:
    """Figs. 9/10 (our variant) on one course: ROI roughness vs the threshold, the rough share, and the CoM
    height per frame, with the frames whose state is wrong marked."""
    records, metrics = inputs.traverse_decisions[course], inputs.traverse
    frames = np.arange(len(records))

    def series(key: str) -> np.ndarray:
        group, name = key.split(".")
        return np.array([record[group][name] for record in records], dtype=np.float64)

    truths = [record["truth"] for record in records]
    states = metrics["states"]
    com = series("decision.com_height_m")
    expected = np.array([states[record["expected_state"]]["com_height_m"] for record in records], dtype=np.float64)
    threshold = float(metrics["roughness_threshold"]["cm"])
    wrong = np.array([record["cause"] is not None for record in records])
    with matplotlib.rc_context(STYLE):
        figure = new_figure(9.5, 6.4)
        grid = figure.subplots(3, 1, sharex=True, height_ratios=(1.3, 1, 1))
        for axes in grid:
            for terrain, start, end in terrain_runs(truths):
                if terrain in TERRAIN_SHADES:
                    axes.axvspan(start - 0.5, end - 0.5, color=TERRAIN_SHADES[terrain], linewidth=0)
            axes.grid(alpha=0.3)
        top = grid[0]
        top.fill_between(frames, series("observation.roughness_cm_p05"), series("observation.roughness_cm_p95"),
                         color="#1f77b4", alpha=0.25, linewidth=0, label="ROI 5th–95th percentile")
        top.plot(frames, series("observation.roughness_cm_median"), color="#1f77b4", linewidth=1.2,
                 label="ROI median")
        top.axhline(threshold, color="#d62728", linestyle="--", linewidth=1.2, label=f"threshold {threshold:g} cm")
        top.set_ylabel("predicted\nroughness (cm)")
        top.legend(loc="upper right", fontsize=7, ncols=3)
        middle = grid[1]
        middle.plot(frames, series("observation.rough_fraction"), color="#9467bd", linewidth=1.2,
                    label="share above the threshold")
        middle.plot(frames, series("observation.deformable_fraction"), color="#2ca02c", linewidth=1.2,
                    label="share sand/grass")
        middle.axhline(float(metrics["majority_fraction"]), color="black", linestyle=":", linewidth=1,
                       label="majority")
        middle.set_ylim(-0.05, 1.05)
        middle.set_ylabel("share of\nROI pixels")
        middle.legend(loc="upper right", fontsize=7, ncols=3)
        bottom = grid[2]
        bottom.step(frames, expected, where="mid", color="black", linestyle="--", linewidth=1,
                    label="reference (policy on the ground truth)")
        bottom.step(frames, com, where="mid", color="#ff7f0e", linewidth=1.6, label="ours")
        if wrong.any():
            bottom.scatter(frames[wrong], com[wrong], marker="x", s=14, color="#d62728", zorder=3,
                           label=f"wrong state ({int(wrong.sum())} frames)")
        heights = {name: float(states[name]["com_height_m"]) for name in STATES}
        bottom.set_yticks(list(heights.values()), [f"{name}\n{value:g} m" for name, value in heights.items()])
        margin = 0.15 * abs(heights["stretched"] - heights["bent"]) or 0.05
        bottom.set_ylim(min(heights.values()) - margin, max(heights.values()) + margin)
        bottom.set_ylabel("CoM height")
        bottom.set_xlabel(f"frame ({float(metrics['frame_rate_hz']):g} per second)")
        bottom.legend(loc="lower right", fontsize=7, ncols=3)
        figure.legend(handles=[Patch(facecolor=TERRAIN_SHADES["rough"], label="ground truth: rough"),
                               Patch(facecolor=TERRAIN_SHADES["deformable"], label="ground truth: sand/grass"),
                               Patch(facecolor="white", edgecolor="#999999", label="ground truth: flat")],
                      loc="outside lower center", ncols=3, frameon=False)
        uri = png_data_uri(figure)
    return FigureImage(key, f"The CoM policy over the course {course}", "Figs. 9 and 10",
                       f"stage traverse → {course_decisions(course)} (per frame), {TRAVERSE_METRICS} (states, "
                       "threshold)",
                       "Per camera frame: the roughness the deployed model predicts in the ROI against the threshold "
                       "(top), the share of ROI pixels above it and of sand/grass against the majority (middle), and "
                       "the CoM height the policy chose beside the reference, crosses where it is wrong (bottom); "
                       "shading: the ground truth under the ROI. The thesis shows photographs (Fig. 9) and hip "
                       "torques (Fig. 10) of the real robot.",
                       uri, "timeline of predicted roughness, rough share and CoM height per frame")


# ----------------------------------------------------------------------------- benchmarks/scaling.py

def scaling_figure(inputs: ReportInputs) -> FigureImage:
    """Each stage's seconds over the release size, log-log, beside a line of slope 1."""
    scaling = inputs.benchmarks["scaling"]
    with matplotlib.rc_context(STYLE):
        figure = new_figure(7.5, 3.6)
        axes = figure.add_subplot()
        for row in scaling["summary"]:
            axes.plot(row["factors"], row["seconds"], marker="o", label=row["stage"])
        factors = sorted({factor for row in scaling["summary"] for factor in row["factors"]})
        if len(factors) > 1:
            start = min(row["seconds"][0] for row in scaling["summary"])
            axes.plot(factors, [start * factor / factors[0] for factor in factors], color="black", linestyle=":",
                      label="linear (slope 1)")
        axes.set_xscale("log")
        axes.set_yscale("log")
        axes.set_xticks(factors, [f"{factor}x" for factor in factors])
        axes.set_xlabel("release size (times the profile's image and patch counts)")
        axes.set_ylabel("seconds")
        figure.legend(loc="outside right upper", fontsize=7)
        uri = png_data_uri(figure)
    return FigureImage("scaling", "Stage time over the release size", "docs/performance.md",
                       f"python -m benchmarks.scaling → {BENCHMARK_FILES['scaling']} (run by hand)",
                       "Each stage's wall time at each release size, on log-log axes: a stage parallel to the dotted "
                       "line grows linearly, a steeper one faster.", uri, "log-log plot of stage seconds over size")


def all_figures(inputs: ReportInputs) -> dict[str, FigureImage]:
    figures = [class_pixel_counts(inputs), segmentation_examples(inputs),
               *(confusion_figure(inputs, network) for network in inputs.networks), segmentation_curves(inputs),
               roughness_examples(inputs), roughness_curves(inputs),
               *(traverse_timeline(inputs, course, "figure-9" if index == 0 else f"figure-9-{course}")
                 for index, course in enumerate(inputs.traverse["course_order"])),
               *([scaling_figure(inputs)] if "scaling" in inputs.benchmarks else [])]
    return {figure.key: figure for figure in figures}
