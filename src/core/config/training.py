"""The training sections of params.yaml: `segmentation_training`, `roughness_training`,
`optimizers` (Sec. III, App. B.1.3, B.2.3, C, Table B.4) and the sweeps' `sweep` table."""

from __future__ import annotations

from dataclasses import dataclass, field

from src.core import paths
from src.core.config.data import AugmentationSettings
from src.core.config.models import TRAINED_NETWORKS
from src.core.config.rules import MAX_BATCH, MAX_EPOCHS, MAX_REPEATS, MAX_THREADS, at_least, choice, count, positive
from src.core.errors import ConfigError

LOSSES = ("berhu", "euclidean")                    # the roughness losses of Table B.4
ROUGHNESS_FEATURES = ("segmentation", "scratch")    # what the branch reads (Fig. 6)
LR_SCHEDULES = ("constant", "cosine")              # src/train/schedule.py
CHECKPOINT_RULES = ("best_val", "last")            # which epoch's weights are kept (src/train/checkpoint_rule.py)
# Each training's validation score the rules rank the epochs by, and whether higher is better.
RANKING = {"segmentation": ("val_mean_iou", True), "roughness": ("val_rmse", False)}
# The experiments (conf/experiment/) `dvc repro` runs and the report reads (dvc.yaml's experiment foreach):
# every thesis figure; `block` decided a default (docs/networks.md) and `enet_branch` the ENet branch's
# resolution (docs/performance.md): those two run by hand.
PIPELINE_EXPERIMENTS = ("networks", "augmentation", "segmentation_lr", "freeze", "roughness_grid", "skip",
                        "kernel_lr", "features", "tap")
SWEEP_STAGES = ("segmentation", "roughness")


def optimizer_rules(settings: object) -> None:
    positive("learning_rate", settings.learning_rate)
    at_least("weight_decay", settings.weight_decay, 0.0)
    at_least("momentum", getattr(settings, "momentum", 0.0), 0.0)


def epoch_rules(settings: object) -> None:
    choice("lr_schedule", settings.lr_schedule, LR_SCHEDULES)
    choice("checkpoint_rule", settings.checkpoint_rule, CHECKPOINT_RULES)


@dataclass
class SGDSettings:
    """SGD with momentum and weight decay: Caffe's update (App. B.1.3). A default here is the
    optimizer's own; conf/ sets the study's values converted from Caffe (src/core/config/caffe_solver.py),
    as for every optimizer below."""

    learning_rate: float
    momentum: float = 0.0
    weight_decay: float = 0.0

    def __post_init__(self) -> None:
        optimizer_rules(self)


@dataclass
class AdamSettings:
    """Adam (Table B.4): betas are Caffe's momentum and momentum2, eps its delta."""

    learning_rate: float
    betas: list[float] = field(default_factory=lambda: [0.9, 0.999])
    eps: float = 1.0e-8
    weight_decay: float = 0.0

    def __post_init__(self) -> None:
        optimizer_rules(self)
        if len(self.betas) != 2 or not all(0.0 <= beta < 1.0 for beta in self.betas):
            raise ConfigError("betas", f"{list(self.betas)}: give two values in [0, 1)")
        positive("eps", self.eps)


@dataclass
class RMSpropSettings:
    """RMSProp (Table B.4): alpha is Caffe's rms_decay, eps its delta; Caffe's RMSProp has no momentum."""

    learning_rate: float
    alpha: float = 0.99
    eps: float = 1.0e-8
    momentum: float = 0.0
    weight_decay: float = 0.0

    def __post_init__(self) -> None:
        optimizer_rules(self)
        if not 0.0 <= self.alpha < 1.0:
            raise ConfigError("alpha", f"{self.alpha}: must be in [0, 1)")
        positive("eps", self.eps)


@dataclass
class OptimizersSettings:
    """`optimizers`: each optimizer of the roughness ablation (Table B.4) with its settings."""

    sgd: SGDSettings
    adam: AdamSettings
    rmsprop: RMSpropSettings


OPTIMIZERS = tuple(OptimizersSettings.__dataclass_fields__)      # sgd, adam, rmsprop


@dataclass
class SegmentationTrainingSettings:
    """`segmentation_training`: fine-tuning SegNet / ENet (Sec. III-A, App. B.1.3, App. C)."""

    epochs: int
    batch_size: int
    learning_rate: float
    momentum: float
    weight_decay: float
    freeze_first_convs: int                        # App. C.1, Fig. C.3: 0, 1 or 2
    # network -> its weights file (SegNet / VGG16; ENet: PyTorch-ENet's or the Caffe import's); null = from scratch
    pretrained: dict[str, str | None] = field(default_factory=dict)
    augmentation: AugmentationSettings = field(default_factory=AugmentationSettings)
    lr_schedule: str = "constant"                  # LR_SCHEDULES (src/train/schedule.py)
    checkpoint_rule: str = "last"                  # CHECKPOINT_RULES: which epoch's weights are kept

    def __post_init__(self) -> None:
        count("epochs", self.epochs, 1, MAX_EPOCHS)
        count("batch_size", self.batch_size, 1, MAX_BATCH)
        optimizer_rules(self)
        count("freeze_first_convs", self.freeze_first_convs, 0, 2)
        epoch_rules(self)
        for network in self.pretrained:
            choice("pretrained", network, TRAINED_NETWORKS)

    def pretrained_for(self, network: str) -> str | None:
        """The weights file `network` starts from, or None (from scratch)."""
        return self.pretrained.get(network) or None

    @property
    def optimizer(self) -> SGDSettings:
        """The study's optimizer for segmentation: SGD at a constant rate."""
        return SGDSettings(self.learning_rate, self.momentum, self.weight_decay)


@dataclass
class InitComparisonSettings:
    """`init_comparison` (Fig. C.2, App. C.1): SegNet fine-tuned from each weights file of `weights`
    (a name -> a path; null: not given) with the rest of segmentation_training; the stage
    compare_init runs it when two or more files are given."""

    network: str = "segnet"                        # the study compared SegNet's initialisations
    weights: dict[str, str | None] = field(default_factory=dict)

    def __post_init__(self) -> None:
        choice("network", self.network, TRAINED_NETWORKS)

    @property
    def given(self) -> dict[str, str]:
        """The named files that are set, in the order of `weights`."""
        return {name: path for name, path in self.weights.items() if path}


@dataclass
class PretrainingSettings:
    """`pretraining` (App. C.1): each network trained on a source task of the raw releases
    (src/data/source_tasks.py), the stand-in for the study's Cityscapes / SUN RGB-D weights; the
    default profile points segmentation_training.pretrained and init_comparison.weights at them.
    Unweighted cross-entropy, SGD, the source photos outside the terrain val split, of which
    `val_fraction` is held out to score each epoch."""

    epochs: int
    batch_size: int
    learning_rate: float
    momentum: float
    weight_decay: float
    val_fraction: float = 0.15
    augmentation: AugmentationSettings = field(default_factory=AugmentationSettings)
    lr_schedule: str = "cosine"
    checkpoint_rule: str = "best_val"

    def __post_init__(self) -> None:
        count("epochs", self.epochs, 1, MAX_EPOCHS)
        count("batch_size", self.batch_size, 1, MAX_BATCH)
        optimizer_rules(self)
        epoch_rules(self)
        if not 0.0 < self.val_fraction < 1.0:
            raise ConfigError("val_fraction", f"{self.val_fraction}: a share strictly between 0 and 1")

    @property
    def optimizer(self) -> SGDSettings:
        return SGDSettings(self.learning_rate, self.momentum, self.weight_decay)


@dataclass
class RoughnessTrainingSettings:
    """`roughness_training`: the branch on the frozen segmentation network (Sec. III-B, App. B.2.3)."""

    network: str                                   # whose weights (models/seg/<network>) the branch reads
    epochs: int
    batch_size: int
    clip_grad_norm: float | None = None            # None: no clipping (conf/ sets 1.0, see docs/training.md)
    augmentation: AugmentationSettings = field(default_factory=AugmentationSettings)
    features: str = "segmentation"                 # ROUGHNESS_FEATURES: the trained network's, or none (scratch)
    lr_schedule: str = "constant"
    checkpoint_rule: str = "last"
    berhu_fraction: float = 0.2                    # berHu's c as a share of the step's largest error (the study's 0.2)

    def __post_init__(self) -> None:
        choice("network", self.network, TRAINED_NETWORKS)
        choice("features", self.features, ROUGHNESS_FEATURES)
        epoch_rules(self)
        positive("berhu_fraction", self.berhu_fraction)
        count("epochs", self.epochs, 1, MAX_EPOCHS)
        count("batch_size", self.batch_size, 1, MAX_BATCH)
        if self.clip_grad_norm is not None:
            positive("clip_grad_norm", self.clip_grad_norm)


@dataclass
class ExperimentsSettings:
    """`experiments`: the study's experiments (conf/experiment/) run over seeds 0 .. seeds - 1; the stage
    experiment@<name> adds the overrides of each part the experiment trains to every point (the
    profile sizes them to its time budget)."""

    seeds: int = 3
    segmentation: list[str] = field(default_factory=list)   # e.g. ["segmentation_training.epochs=6"]
    roughness: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        count("seeds", self.seeds, 1, MAX_REPEATS)


@dataclass
class SweepSettings:
    """`sweep` (conf/sweep.yaml): where a sweep's jobs read their data and where its table goes."""

    name: str | None = None                        # the table's folder name; None = made from the overrides
    terrain_dir: str = paths.TERRAIN.as_posix()
    roughness_dir: str = paths.ROUGHNESS.as_posix()
    camera_dir: str | None = paths.CAMERA.as_posix()   # the held-out camera split, also scored; None = none
    reports_dir: str = paths.SWEEPS.as_posix()
    stages: list[str] = field(default_factory=lambda: list(SWEEP_STAGES))
    segmentation_weights: str | None = None        # model.pt of a roughness-only sweep
    threads: int | None = None                     # torch threads per job; None = one per core
    figure: str | None = None                      # the thesis figure / table an experiment reproduces
    reference: dict[str, str] = field(default_factory=dict)   # swept key -> the setting the others are compared with
    overwrite: bool = False                        # write the table into a folder that holds other files too

    def __post_init__(self) -> None:
        if not self.stages or any(stage not in SWEEP_STAGES for stage in self.stages):
            raise ConfigError("stages", f"{list(self.stages)}: choose one or both of {', '.join(SWEEP_STAGES)}")
        if "segmentation" in self.stages and self.segmentation_weights:
            raise ConfigError("segmentation_weights", "is for a roughness-only sweep (sweep.stages=[roughness]); "
                                                      "this one trains the segmentation network itself")
        if "segmentation" not in self.stages and not self.segmentation_weights:
            raise ConfigError("segmentation_weights", "a roughness-only sweep needs the segmentation network's "
                                                      "model.pt (e.g. models/seg/segnet/model.pt)")
        if self.threads is not None:
            count("threads", self.threads, 1, MAX_THREADS)
