"""The experiments whose thesis figure is a training curve (Fig. 2's networks, Fig. B.4, Fig. B.6,
Table B.4's grid and Fig. C.2), drawn over the seeds: per setting, the validation metric after each
epoch as the mean over the seeds, in a band of ± one sample standard deviation. From the experiment
stage's curves.csv (one row per job, training and epoch) joined to results.csv (each job's setting),
and from compare_init's models/init/curves.csv (one row per weights file, seed and epoch)."""

from __future__ import annotations

from dataclasses import dataclass

import matplotlib
import numpy as np
from matplotlib.ticker import MaxNLocator

from src.report import thesis
from src.report.experiments import experiment_sweeps, setting_keys
from src.report.figures import STYLE, FigureImage, new_figure, png_data_uri
from src.report.formatting import format_number
from src.report.inputs import INIT_MODELS, ReportInputs, Sweep


@dataclass(frozen=True)
class CurveFigure:
    """What the thesis drew for one experiment, and which of its trainings' metrics."""

    part: str            # the training whose history is drawn: segmentation | roughness
    metric: str
    axis: str
    thesis: str          # what the thesis's figure shows


CURVE_FIGURES = {
    "networks": CurveFigure("segmentation", "val_mean_iou", "validation mean IoU",
                            "The thesis's Fig. 2 gives the two networks' final class-average accuracy and mean IoU "
                            "on its validation set, SegNet ahead of ENet; it draws no curve."),
    "segmentation_lr": CurveFigure("segmentation", "val_mean_iou", "validation mean IoU",
                                   "The thesis's Fig. B.4: SegNet's mean IoU per epoch at learning rates 0.01 and "
                                   "0.001; at 0.01 it peaks low, at 0.001 it climbs higher."),
    "skip": CurveFigure("roughness", "val_rmse", "validation RMSE (cm)",
                        "The thesis's Fig. B.6: the branch's RMSE per epoch with and without its skip connection; "
                        "it falls faster with it."),
    "roughness_grid": CurveFigure("roughness", "val_rmse", "validation RMSE (cm)",
                                  "The thesis's Table B.4 gives each optimizer x loss's final validation RMSE and "
                                  "RMSLE (SGD with berHu lowest); it draws no curve."),
}


@dataclass(frozen=True)
class SeedBand:
    """One setting's curve over the seeds: per epoch, the mean, the sample std (NaN with one seed) and
    how many seeds reached that epoch."""

    epochs: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    seeds: np.ndarray


def setting_title(keys: list[str], values: tuple) -> str:
    if len(keys) == 1:
        return str(values[0])
    return ", ".join(f"{key}={value}" for key, value in zip(keys, values, strict=True))


def bands(curves, keys: list[str], metric: str) -> dict[str, SeedBand]:
    """The band of each setting (`keys`' values) of `curves` (one row per seed and epoch), in the order
    the settings first appear."""
    found = {}
    for values, group in curves.groupby(keys, sort=False):
        by_epoch = group.groupby("epoch")[metric]
        found[setting_title(keys, values)] = SeedBand(
            by_epoch.mean().index.to_numpy(), by_epoch.mean().to_numpy(), by_epoch.std(ddof=1).to_numpy(),
            by_epoch.count().to_numpy())
    return found


def seed_bands(sweep: Sweep, part: str, metric: str) -> dict[str, SeedBand]:
    """Each setting's band, in the order of the sweep's jobs; jobs that failed are left out."""
    keys = setting_keys(sweep)
    finished = sweep.frame[sweep.frame["error"].isna()][["job", *keys]]
    return bands(sweep.curves[sweep.curves["part"] == part][["job", "epoch", metric]].merge(finished, on="job"),
                 keys, metric)


def last_epoch_phrase(bands: dict[str, SeedBand]) -> str:
    """What ours shows at the last epoch: each setting's mean ± std over its seeds."""
    parts = []
    for title, band in bands.items():
        spread = "" if np.isnan(band.std[-1]) else f" ± {format_number(float(band.std[-1]))}"
        parts.append(f"{title} {format_number(float(band.mean[-1]))}{spread} ({int(band.seeds[-1])} seeds)")
    return f"Ours after epoch {int(max(band.epochs[-1] for band in bands.values()))}: {'; '.join(parts)}."


def band_plot(found: dict[str, SeedBand], axis: str) -> str:
    """A line per setting (the mean over the seeds) in its band ± one std, as a PNG URI."""
    with matplotlib.rc_context(STYLE):
        figure = new_figure(6.5, 3.2)
        axes = figure.add_subplot()
        for title, band in found.items():
            line, = axes.plot(band.epochs, band.mean, marker="o", markersize=3, label=title)
            axes.fill_between(band.epochs, band.mean - band.std, band.mean + band.std, color=line.get_color(),
                              alpha=0.2, linewidth=0)
        axes.set_xlabel("epoch")
        axes.xaxis.set_major_locator(MaxNLocator(integer=True))
        axes.set_ylabel(axis)
        axes.grid(alpha=0.3)
        axes.legend(fontsize=7)
        return png_data_uri(figure)


def curve_figure(sweep: Sweep, shown: CurveFigure) -> FigureImage:
    """One experiment's curves over the seeds."""
    bands = seed_bands(sweep, shown.part, shown.metric)
    uri = band_plot(bands, shown.axis)
    figure_name = sweep.info.get("figure") or sweep.name
    return FigureImage(f"seed-curves-{sweep.name}", f"{figure_name}: {shown.axis} per epoch over the seeds",
                       figure_name,
                       f"stage {sweep.info.get('stage') or sweep.name} → {sweep.curves_csv}, {sweep.csv}",
                       f"{shown.thesis} Here: each setting's mean over the seeds, the band ± one sample standard "
                       f"deviation. {last_epoch_phrase(bands)}", uri, f"{shown.axis} per epoch, per setting")


def init_figures(inputs: ReportInputs) -> dict[str, FigureImage]:
    """Fig. C.2 where compare_init trained: the network fine-tuned from each initial weights file, mean IoU
    per epoch over the seeds (none where it had fewer than two files)."""
    if not inputs.init_comparison["trained"]:
        return {}
    found = bands(inputs.init_seed_curves.assign(start=lambda frame: "from " + frame["name"]), ["start"],
                  "val_mean_iou")
    network = thesis.NETWORK_TITLES.get(inputs.init_comparison["network"], inputs.init_comparison["network"])
    figure = FigureImage("figure-c2", f"{network}: validation mean IoU per epoch from each initial weights file",
                         "Fig. C.2", f"stage compare_init → {INIT_MODELS}/curves.csv",
                         "The thesis's Fig. C.2: SegNet fine-tuned from Cityscapes weights does better than from "
                         "SUN-RGBD's, an indoor dataset less related to terrain. Here: each file's mean over the "
                         "seeds, the band ± one sample standard deviation (the table above scores each seed at the "
                         f"epoch its checkpoint rule kept). {last_epoch_phrase(found)}",
                         band_plot(found, "validation mean IoU"), "validation mean IoU per epoch per initialisation")
    return {figure.key: figure}


def experiment_curve_figures(inputs: ReportInputs) -> dict[str, FigureImage]:
    """The curve figure of each experiment that has one and wrote its curves, by the experiment's table key."""
    return {f"experiment-{name}": curve_figure(sweep, CURVE_FIGURES[name])
            for name, sweep in experiment_sweeps(inputs).items()
            if name in CURVE_FIGURES and sweep.curves is not None and len(sweep.curves)}
