"""The whole of params.yaml as one typed tree: `Params`, with a dataclass per section.

conf/ keeps the values (Hydra composes them into params.yaml); these classes are their types and
range rules, so every stage, sweep job and public function reads settings already checked."""

from __future__ import annotations

from dataclasses import dataclass, field

from src.core.config.data import (
    CameraSplitSettings,
    DataSettings,
    RoughnessSettings,
    SynthesizeSettings,
    TerrainSettings,
)
from src.core.config.evaluation import BenchmarkSettings, EvaluateSettings, ReportSettings
from src.core.config.models import (
    DEVICES,
    TRAINED_NETWORKS,
    BranchSettings,
    ExportSettings,
    InferenceSettings,
    ModelsSettings,
)
from src.core.config.robot import DriveSettings, PolicySettings
from src.core.config.rules import MAX_SEED, choice, count
from src.core.config.training import (
    LOSSES,
    OPTIMIZERS,
    ExperimentsSettings,
    InitComparisonSettings,
    OptimizersSettings,
    PretrainingSettings,
    RoughnessTrainingSettings,
    SegmentationTrainingSettings,
    SweepSettings,
)


@dataclass
class Params:
    """params.yaml. `model`, `optimizer` and `loss` select what is deployed and reported as selected
    (the stages train both networks and the whole optimizer x loss grid)."""

    seed: int
    device: str                       # where training runs: cpu | cuda
    model: str                        # segmentation network: segnet | enet
    optimizer: str                    # roughness branch optimizer (Table B.4)
    loss: str                         # roughness loss (Table B.4)
    profile: str                      # conf/profile/: smoke | default | thesis
    models: ModelsSettings
    roughness_branch: BranchSettings
    inference: InferenceSettings
    segmentation_training: SegmentationTrainingSettings
    pretraining: PretrainingSettings
    init_comparison: InitComparisonSettings
    roughness_training: RoughnessTrainingSettings
    optimizers: OptimizersSettings
    experiments: ExperimentsSettings
    synthesize: SynthesizeSettings
    camera_split: CameraSplitSettings
    terrain: TerrainSettings
    roughness: RoughnessSettings
    export: ExportSettings
    evaluate: EvaluateSettings
    benchmark: BenchmarkSettings
    report: ReportSettings
    robot: PolicySettings
    traverse: DriveSettings
    data: DataSettings

    def __post_init__(self) -> None:
        count("seed", self.seed, 0, MAX_SEED)
        choice("device", self.device, DEVICES)
        choice("model", self.model, TRAINED_NETWORKS)
        choice("optimizer", self.optimizer, OPTIMIZERS)
        choice("loss", self.loss, LOSSES)
        self.traverse.check_against(self.robot)


@dataclass
class SweepParams(Params):
    """What a sweep job reads (conf/sweep.yaml): params.yaml's tree and the `sweep` table."""

    sweep: SweepSettings = field(default_factory=SweepSettings)
