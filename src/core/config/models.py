"""The network sections of params.yaml: `models`, `roughness_branch`, `inference`, `export`
(App. B.1.2, Sec. III-A/B, Fig. B.6 / B.7, App. A), and the names a config may choose from."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from src.core.config.rules import choice, pair, positive, within

SEGMENTATION_NETWORKS = ("segnet", "enet", "fcn8s")   # what build_model builds (App. B.1.2)
TRAINED_NETWORKS = ("segnet", "enet")                 # what the pipeline trains and compares (Fig. 2)
# ENet with the lighter roughness branch that real time uses (docs/performance.md): the first up-projection only
# (half resolution, then bilinear) with 3x3 first kernels. Its val RMSE on the embedded default is within the seed
# spread of the study's branch (experiment enet_branch); deployed by roughness_branch.resolution=half, main_kernel=3.
REALTIME_BRANCH = {"resolution": "half", "main_kernel": 3}
NAMED_BRANCHES = {"enet_roughness_realtime": REALTIME_BRANCH}
# a network with the roughness branch (Fig. 1): the study's branch, or a named one
WITH_ROUGHNESS = ("segnet_roughness", "enet_roughness", *NAMED_BRANCHES)
MODEL_NAMES = SEGMENTATION_NETWORKS + WITH_ROUGHNESS
BRANCH_KERNELS = (5, 3)                               # the up-projections' first kernel: study, Fig. B.7
BRANCH_BLOCKS = ("thesis", "fcrn")                    # the up-projection as App. B.2.2 has it | as FCRN has it
BRANCH_RESOLUTIONS = ("full", "half")                 # the branch upsamples to the input | to half of it, then bilinear
# where the branch attaches (src/models/segnet.py, enet.py: `tap(x, at)`): the second pooling layer, the study's
# (Sec. III-B) | one pooling deeper, which the study reports "did not improve the regression performance"
BRANCH_TAPS = ("pool2", "pool3")
DEVICES = ("cpu", "cuda")
# the input a network's weights expect (src/models/preprocessing.py): RGB / 255 | torchvision's |
# Caffe SegNet's BGR 0-255 | the Caffe VGG16's BGR 0-255 minus the ILSVRC mean
PREPROCESSINGS = ("unit", "imagenet", "caffe_bgr", "caffe_bgr_mean")
# whose published structure ENet follows (src/models/enet.py ENET_LAYOUTS): the authors' Torch reference
# (trained here from scratch) | TimoSaemann/ENet's Caffe model | davidtvs/PyTorch-ENet's checkpoints
ENET_LAYOUT_NAMES = ("torch", "caffe", "pytorch_enet")


def base_network(name: str) -> str:
    """The segmentation network of a model name: `enet` for enet, enet_roughness, enet_roughness_realtime."""
    return name.split("_", 1)[0]


@dataclass
class WidthSettings:
    """SegNet's / FCN-8s's settings: `width` scales every channel count (1.0 = the published one);
    `preprocessing`: the input convention of its weights (unit when trained here from scratch)."""

    width: float = 1.0
    preprocessing: str = "unit"

    def __post_init__(self) -> None:
        positive("width", self.width)
        choice("preprocessing", self.preprocessing, PREPROCESSINGS)


@dataclass
class ENetSettings:
    """ENet: the published network (Paszke et al. 2016); `preprocessing`: the input convention of
    its weights; `layout`: whose published structure it follows, so that those weights load
    (torch: trained here from scratch; caffe, pytorch_enet: src/models/enet.py)."""

    preprocessing: str = "unit"
    layout: str = "torch"

    def __post_init__(self) -> None:
        choice("preprocessing", self.preprocessing, PREPROCESSINGS)
        choice("layout", self.layout, ENET_LAYOUT_NAMES)


@dataclass
class ModelsSettings:
    """`models`: the settings of each network build_model knows."""

    segnet: WidthSettings
    enet: ENetSettings
    fcn8s: WidthSettings

    def of(self, network: str) -> dict:
        """The keywords build_model takes for `network` (the base network of a `*_roughness*` name)."""
        return asdict(getattr(self, base_network(network)))


@dataclass
class BranchSettings:
    """`roughness_branch`: the up-projection branch (Sec. III-B, App. B.2). `tap`: where it attaches;
    Sec. III-B: "a new branch embodying the roughness module is added to the second pooling layer of
    the model. Adding the module to a deeper layer than a second pooling layer did not improve the
    regression performance" (pool2), which experiment `tap` checks against pool3."""

    main_kernel: int = 5          # first convolution of each up-projection's main path (Fig. B.7: 3)
    skip: bool = True             # the up-projections' shortcut path (Fig. B.6: without)
    block: str = "thesis"         # thesis: ReLU after both main convs, no BN on the shortcut | fcrn
    resolution: str = "full"      # full: the study's two up-projections | half: one, then bilinear (real time)
    tap: str = "pool2"            # pool2: the study's (Sec. III-B) | pool3: one pooling deeper, one up-projection more

    def __post_init__(self) -> None:
        choice("main_kernel", self.main_kernel, BRANCH_KERNELS)
        choice("block", self.block, BRANCH_BLOCKS)
        choice("resolution", self.resolution, BRANCH_RESOLUTIONS)
        choice("tap", self.tap, BRANCH_TAPS)


@dataclass
class InferenceSettings:
    """`inference`: the study's rule (Sec. III-A): a top softmax probability below it -> unlabelled."""

    confidence_threshold: float

    def __post_init__(self) -> None:
        within("confidence_threshold", self.confidence_threshold, 0.0, 1.0)


@dataclass
class ExportSettings:
    """`export`: stage export_model (Sec. V-B, App. A)."""

    fold_batchnorm: bool
    check_size: list[int]          # [height, width] the ONNX graph is compared with PyTorch at

    def __post_init__(self) -> None:
        pair("check_size", self.check_size)
