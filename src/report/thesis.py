"""The thesis's numbers that the report sets beside ours, each with the table or figure it comes from
(cited by section; docs/study.md lists them). Nothing here is measured: these are quotations."""

from __future__ import annotations

from dataclasses import dataclass

from src.core.terrain_classes import TERRAIN_CLASSES
from src.sizes import ROBOT_INPUT, size_text


@dataclass(frozen=True)
class ThesisValue:
    """One number of the thesis; `value` None when the thesis shows it only in a plot. `printed` is
    the number as the thesis prints it (0.6650, not 0.665)."""

    value: float | None
    reference: str
    printed: str | None = None


def printed(text: str, reference: str) -> ThesisValue:
    """A thesis number from its printed form: printed("0.6650", "Table B.4")."""
    return ThesisValue(float(text), reference, text)


CLASS_TITLES = {"sand": "sand", "wood": "wood", "stone": "stone", "metal": "metal",
                "road_sidewalk": "road/sidewalk", "grass": "grass", "unlabelled": "unlabelled"}
NETWORK_TITLES = {"segnet": "SegNet", "enet": "ENet", "fcn8s": "FCN-8"}
OPTIMIZER_TITLES = {"sgd": "SGD", "adam": "Adam", "rmsprop": "RMSProp"}
LOSS_TITLES = {"berhu": "berHu", "euclidean": "Euclidean"}

# Where the thesis ran: Caffe on a 12 GB GPU (App. B.2.1), real datasets.
THESIS_DEVICE = "the thesis's GPU (Caffe, 12 GB; model not named)"

# Table B.3 (and Fig. 2): per-class IoU on the validation set.
_IOU = {
    "segnet": ("0.4203", "0.6218", "0.5146", "0.4369", "0.2165", "0.5966"),
    "enet": ("0.3627", "0.5903", "0.2528", "0.2394", "0.1969", "0.5667"),
}
PER_CLASS_IOU = {network: {name: printed(text, "Table B.3") for name, text in zip(TERRAIN_CLASSES, values, strict=True)}
                 for network, values in _IOU.items()}

# Fig. 2 is a bar chart: the text gives no number. Its mean IoU is the mean of Table B.3's row.
MEAN_IOU = {network: printed(f"{sum(map(float, values)) / len(values):.4f}", "mean of Table B.3 (Fig. 2 plots it)")
            for network, values in _IOU.items()}
CLASS_AVERAGE_ACCURACY = {network: ThesisValue(None, "Fig. 2 (bar chart; no number in the text)")
                          for network in _IOU}

# Table B.4: validation RMSE / RMSLE of the roughness branch, optimizer x loss (cm).
_ROUGHNESS = {
    "adam-berhu": ("0.5797", "0.1559"), "adam-euclidean": ("0.6650", "0.1742"),
    "rmsprop-berhu": ("0.5579", "0.1540"), "rmsprop-euclidean": ("0.5675", "0.1618"),
    "sgd-berhu": ("0.4335", "0.1119"), "sgd-euclidean": ("0.4350", "0.1123"),
}
ROUGHNESS_ERRORS = {name: {"rmse": printed(rmse, "Table B.4"), "rmsle": printed(rmsle, "Table B.4")}
                    for name, (rmse, rmsle) in _ROUGHNESS.items()}
THESIS_SELECTED_ROUGHNESS = "sgd-berhu"   # App. B.2.3: "SGD is found to give the best performance"

# Table I: prior work [24] (roughness from IMU accelerations, another measure), quoted, not rerun.
PRIOR_WORK = (
    {"architecture": "TerrainNet", "optimizer": "RMSprop", "loss": "Euclidean",
     "rmse": printed("6.4219", "Table I"), "rmsle": ThesisValue(None, "Table I (not reported)")},
    {"architecture": "cifar10", "optimizer": "Adadelta", "loss": "Euclidean",
     "rmse": printed("5.9741", "Table I"), "rmsle": ThesisValue(None, "Table I (not reported)")},
)
TABLE_I_OURS = ("sgd-euclidean", "sgd-berhu")   # Table I's "Ours" rows = Table B.4's SGD rows

# Table B.1: inference time at 256x512 on the thesis's GPU (BN merged: App. A, Sec. IV-B.1).
INFERENCE_SIZE = "256x512"
INFERENCE = {
    "fcn8s": {"ms": printed("71.4011", "Table B.1"), "fps": printed("14", "Table B.1")},
    "segnet": {"ms": printed("18.54", "Table B.1"), "fps": printed("54.79", "Table B.1")},
    "enet": {"ms": printed("10.25", "Table B.1"), "fps": printed("97.56", "Table B.1")},
}

# Table A.1: SegNet before / after merging batch normalization into the convolutions.
BATCHNORM_MERGE = {"before": printed("23.4988", "Table A.1"), "after": printed("18.54", "Table A.1")}

# Sec. V-B: the full model (segmentation + roughness) at 256x512; on the robot the input is the
# bottom 192x384 crop, for which the thesis gives no time.
ROBOT_CROP_SIZE = size_text(ROBOT_INPUT)
FULL_MODEL = {INFERENCE_SIZE: printed("30.59", "Sec. V-B"),
              ROBOT_CROP_SIZE: ThesisValue(None, "Sec. V-B (the robot's input; no time given)")}

# Sec. IV-B.2: the ground-truth roughness range and the (under-estimated) predicted range, cm.
GROUND_TRUTH_RANGE_CM = (printed("0", "Sec. IV-B.2"), printed("3.7", "Sec. IV-B.2"))
PREDICTED_RANGE_CM = (printed("0.05", "Sec. IV-B.2"), printed("1.4", "Sec. IV-B.2"))

# Sec. IV-A: dataset sizes.
TERRAIN_IMAGES = printed("1380", "Sec. IV-A.1 (65 % train / 35 % val)")
TERRAIN_TRAIN_FRACTION = 0.65
TERRAIN_SELECTION = ("images with maximum scene variability and minimal class imbalance; OpenSurfaces for "
                     "wood and metal only (Sec. IV-A.1, App. D.1); the procedure is not given")
# Sec. IV-B.1, Fig. 4: ADE "path" was labelled ("the labels corresponding to the class 'path' ... contain
# both sand and road"); the class it was given is not stated.
ADE_PATH_LABEL = "labelled (sand or road: not stated)"
ADE_PATH_REFERENCE = "Sec. IV-B.1, Fig. 4: its path labels hold both sand and road"
ROUGHNESS_PATCHES = {"train": printed("1375", "Sec. IV-A.2"), "val": printed("880", "Sec. IV-A.2")}

# Table B.2: mean IoU on public benchmarks, from the networks' own papers (quoted, not rerun).
PUBLIC_BENCHMARKS = ("CamVid", "SUN RGB-D", "Cityscapes")
PUBLIC_BENCHMARK_MEAN_IOU = {
    "fcn8s": (printed("0.5080", "Table B.2"), printed("0.2633", "Table B.2"), printed("0.6530", "Table B.2")),
    "segnet": (printed("0.5718", "Table B.2"), printed("0.2746", "Table B.2"), printed("0.5610", "Table B.2")),
    "enet": (printed("0.5130", "Table B.2"), printed("0.1970", "Table B.2"), printed("0.5830", "Table B.2")),
}

# Sec. V-B, V-C: the robot application (Fig. 9, Fig. 10). The hold time ("allowed to roll for a certain
# duration") and any switching latency are not given.
ROBOT_THRESHOLD_CM = printed("0.3", "Sec. V-C (on the model's output, footnote 2)")
ROBOT_FRAME_RATE_HZ = printed("30", "Sec. V-B (Kinect v1 frames fed at 30 fps)")
ROBOT_STATES = {
    "stretched": {"com_height_m": printed("0.95", "Sec. V-C"), "support_polygon_m2": printed("0.36", "Sec. V-C")},
    "bent": {"com_height_m": printed("0.75", "Sec. V-C"), "support_polygon_m2": printed("0.63", "Sec. V-C")},
}
ROBOT_RULE = ("the majority of the ROI's pixels above the threshold → bent; after rough → flat, keep rolling bent "
              "for a speed-dependent time (Sec. V-C)")


# The conclusions the study draws from its ablations, each as "`better` beats `than` on `metric`", for
# the experiments of conf/experiment/ (python -m src.sweep +experiment=<name>) and stage compare_init
# (experiment INIT_COMPARISON, settings {"weights": <name>}) to support or contradict.
INIT_COMPARISON = "init_comparison"
# Without the study's files, the pretrain stage's source tasks stand in for them (docs/training.md, "Initial
# weights"): ADE20K's scene classes for Cityscapes' street scenes, OpenSurfaces' substances for SUN RGB-D's
# indoor scenes.
INIT_STAND_INS = {"cityscapes": "scenes", "sun_rgbd": "materials"}


@dataclass(frozen=True)
class Claim:
    experiment: str
    statement: str
    reference: str
    metric: str                       # a metric of the sweep tables (src/core/outputs.py SweepMetrics)
    higher_is_better: bool
    better: dict[str, str]            # swept key -> value of the setting the thesis prefers
    than: dict[str, str]


def optimizer_claims() -> tuple[Claim, ...]:
    """Table B.4 / App. B.2.3: SGD is the best optimizer, with either loss and on either error."""
    return tuple(
        Claim("roughness_grid", f"SGD beats {title} ({loss_title}, {error})", "Table B.4, App. B.2.3",
              f"val_{error.lower()}", False, {"optimizer": "sgd", "loss": loss}, {"optimizer": other, "loss": loss})
        for loss, loss_title in (("berhu", "berHu"), ("euclidean", "Euclidean"))
        for error in ("RMSE", "RMSLE")
        for other, title in (("adam", "Adam"), ("rmsprop", "RMSProp")))


KERNEL_5_AT_1E7 = {"roughness_branch.main_kernel": "5", "optimizers.sgd.learning_rate": "5e-4"}
CLAIMS = (
    Claim("networks", "SegNet segments better than ENet (mean IoU)", "Fig. 2, Table B.3", "val_mean_iou", True,
          {"model": "segnet"}, {"model": "enet"}),
    Claim("networks", "SegNet segments better than ENet (class-average accuracy)", "Fig. 2",
          "val_class_average_accuracy", True, {"model": "segnet"}, {"model": "enet"}),
    *optimizer_claims(),
    *(Claim("roughness_grid", f"berHu gives a lower final error than Euclidean (SGD, {error})",
            "Sec. III-B, Table I, Table B.4", f"val_{error.lower()}", False, {"optimizer": "sgd", "loss": "berhu"},
            {"optimizer": "sgd", "loss": "euclidean"}) for error in ("RMSE", "RMSLE")),
    Claim("augmentation", "the photometric augmentation improves the segmentation", "Fig. 4, App. C.2",
          "val_mean_iou", True, {"segmentation_training.augmentation.photometric_probability": "0.25"},
          {"segmentation_training.augmentation.photometric_probability": "0.0"}),
    Claim("augmentation", "the photometric augmentation makes the segmentation generalise to another camera "
          "(mean IoU on the held-out camera split)", "Sec. IV-B.1, Fig. 4, App. C.2", "camera_mean_iou", True,
          {"segmentation_training.augmentation.photometric_probability": "0.25"},
          {"segmentation_training.augmentation.photometric_probability": "0.0"}),
    Claim("segmentation_lr", "lr 1e-3 reaches a higher mean IoU than 1e-2", "Fig. B.4, App. B.1.3", "val_mean_iou",
          True, {"segmentation_training.learning_rate": "1e-3"}, {"segmentation_training.learning_rate": "1e-2"}),
    Claim(INIT_COMPARISON, "the Cityscapes weights initialise SegNet better than SUN RGB-D's", "Fig. C.2, App. C.1",
          "val_mean_iou", True, {"weights": "cityscapes"}, {"weights": "sun_rgbd"}),
    Claim("freeze", "freezing the first convolution beats fine-tuning every layer", "App. C.1, Fig. C.3",
          "val_mean_iou", True, {"segmentation_training.freeze_first_convs": "1"},
          {"segmentation_training.freeze_first_convs": "0"}),
    Claim("freeze", "freezing the second convolution too underfits", "App. C.1, Fig. C.3", "val_mean_iou", True,
          {"segmentation_training.freeze_first_convs": "1"}, {"segmentation_training.freeze_first_convs": "2"}),
    Claim("freeze", "fine-tuning every layer overfits: a frozen first layer generalises better to another camera "
          "(mean IoU on the held-out camera split)", "App. C.1, Fig. C.3", "camera_mean_iou", True,
          {"segmentation_training.freeze_first_convs": "1"}, {"segmentation_training.freeze_first_convs": "0"}),
    Claim("tap", "attaching the branch deeper than the second pooling layer does not improve it (pool2 at least as "
          "good as pool3; equality itself cannot be shown, the detectable difference bounds a gain)", "Sec. III-B",
          "val_rmse", False, {"roughness_branch.tap": "pool2"}, {"roughness_branch.tap": "pool3"}),
    Claim("skip", "the shortcut branch lowers the roughness error (faster convergence)", "Fig. B.6, App. B.2.2",
          "val_rmse", False, {"roughness_branch.skip": "true"}, {"roughness_branch.skip": "false"}),
    *(Claim("kernel_lr", f"a 5x5 first kernel captures roughness better than 3x3 ({title})", "Fig. B.7, App. B.2.2",
            metric, higher, KERNEL_5_AT_1E7, {**KERNEL_5_AT_1E7, "roughness_branch.main_kernel": "3"})
      for metric, title, higher in (("val_range_ratio", "the predicted range, what the thesis judged by eye", True),
                                    ("val_rmse", "RMSE", False))),
    Claim("kernel_lr", "1e-6 (5e-3 here) has a lower RMSE than 1e-7 (5e-4 here)", "App. B.2.3, Fig. B.7", "val_rmse",
          False, {**KERNEL_5_AT_1E7, "optimizers.sgd.learning_rate": "5e-3"}, KERNEL_5_AT_1E7),
    Claim("kernel_lr", "yet 1e-7 predicts better: the predicted range is wider than at 1e-6", "App. B.2.3, Fig. B.7",
          "val_range_ratio", True, KERNEL_5_AT_1E7, {**KERNEL_5_AT_1E7, "optimizers.sgd.learning_rate": "5e-3"}),
    Claim("features", "the appearance features lessen the under-estimation of roughness (the predicted range "
          "shrinks less than from scratch)", "Sec. IV-B.2, Fig. 6", "val_range_ratio", True,
          {"roughness_training.features": "segmentation"}, {"roughness_training.features": "scratch"}),
)
