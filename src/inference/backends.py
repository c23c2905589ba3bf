"""The deployed network behind one interface, `predict(images) -> (labels, roughness_cm)`, on four backends.

PyTorchBackend, CompiledBackend (torch.compile), AheadOfTimeBackend (AOTInductor) run model.pt, BN folded
(App. A); OnnxBackend runs model.onnx; `open_backend(path, backend)` picks one; all refuse non-finite models.
docs/robot.md, "Running the model on images and video", has the details.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from src.core.errors import DataError
from src.core.files import check_regular_file
from src.core.terrain_classes import NUM_TERRAIN_CLASSES
from src.deploy.deployed import load_deployed
from src.deploy.export import INPUT_NAME
from src.evaluation.confidence import WithConfidenceRule, labels_from_logits
from src.inference.compiled import AheadOfTimeNetwork, CompiledNetwork
from src.models.fold import fold_batchnorm
from src.models.weights import read_checkpoint

BACKENDS = ("auto", "pytorch", "compiled", "aot", "onnx")
OUTPUT_NAMES = ("logits", "roughness")
METADATA_KEYS = ("network", "num_classes", "confidence_threshold")
PROBE_SIZE = (64, 128)        # the probe image's height and width: every network's minimum and more


def probe_image() -> np.ndarray:
    """(1, 3, H, W) float32 in [0, 1]: a fixed, seeded image with texture, the same on every machine."""
    return np.random.default_rng(0).integers(0, 256, (1, 3, *PROBE_SIZE)).astype(np.float32) / np.float32(255.0)


def check_finite(path: Path, outputs: dict[str, np.ndarray]) -> None:
    """A DataError naming the first of `outputs` (weights or a forward pass's outputs) with a NaN or infinity."""
    for name, values in outputs.items():
        if not np.isfinite(values).all():
            raise DataError(path, f"{name} is not finite (NaN or infinity): refused, its predictions would be "
                                  "garbage")


def check_finite_model(path: Path, model: torch.nn.Module) -> None:
    """The weights and buffers of `model` (a TerrainModel), then its logits and roughness on the probe."""
    check_finite(path, {f"weight {name}": tensor.numpy() for name, tensor in model.state_dict().items()
                        if tensor.is_floating_point()})
    with torch.inference_mode():
        logits, roughness = model.eval()(torch.from_numpy(probe_image()))
    check_finite(path, {"the logits of a probe image": logits.numpy(),
                        "the roughness of a probe image": roughness.numpy()})


def confidence_threshold(path: Path, metadata: dict) -> float:
    """The deployed model's confidence threshold (inference.confidence_threshold when it was exported)."""
    value = metadata.get("confidence_threshold")
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0.0 <= value <= 1.0:
        raise DataError(path, f"confidence_threshold must be a number in [0, 1], found {value!r} "
                              "(stage export_model writes it)")
    return float(value)


def check_class_count(path: Path, num_classes: int) -> None:
    """The policy reads the six terrain classes of Table D.1 (label 6 = unlabelled)."""
    if num_classes != NUM_TERRAIN_CLASSES:
        raise DataError(path, f"a model of {num_classes} classes; the robot policy needs the "
                              f"{NUM_TERRAIN_CLASSES} terrain classes of Table D.1")


class PyTorchBackend:
    name = "pytorch"

    def __init__(self, model: torch.nn.Module, metadata: dict, path: Path | None = None, fold: bool = True):
        """`model` (a TerrainModel) with its deployed metadata; `fold` merges BN as on the robot."""
        self.path, self.metadata = path, metadata
        self.network, self.num_classes = str(metadata["network"]), int(metadata["num_classes"])
        self.threshold = confidence_threshold(path or Path("<model>"), metadata)
        check_class_count(path or Path("<model>"), self.num_classes)
        self.model = self.prepare(WithConfidenceRule(model, self.threshold), fold)

    @staticmethod
    def prepare(model: torch.nn.Module, fold: bool) -> torch.nn.Module:
        """`model` (images -> labels, roughness) as this backend runs it."""
        return fold_batchnorm(model) if fold else model.eval()

    @classmethod
    def load(cls, path: Path, fold: bool = True) -> PyTorchBackend:
        model, metadata = load_deployed(path)
        check_finite_model(path, model)
        try:
            return cls(model, metadata, path, fold)
        except ValueError as error:   # fold_batchnorm: a BN that does not follow a convolution
            raise DataError(path, f"cannot fold its batch norm ({error})") from error

    @torch.inference_mode()
    def predict(self, images: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        labels, roughness = self.model(torch.from_numpy(images))
        return labels.numpy(), roughness.numpy()


class CompiledBackend(PyTorchBackend):
    """The PyTorch backend with the folded network compiled (src.inference.compiled): the fastest fp32
    path on the CPU; the first frame of each size compiles."""

    name = "compiled"

    @staticmethod
    def prepare(model: torch.nn.Module, fold: bool) -> torch.nn.Module:   # noqa: ARG004 (always folded)
        return CompiledNetwork(model, winograd="wide")


class AheadOfTimeBackend(PyTorchBackend):
    """The PyTorch backend with the folded network compiled ahead of time (AOTInductor); the first frame
    of each size compiles."""

    name = "aot"

    @staticmethod
    def prepare(model: torch.nn.Module, fold: bool) -> torch.nn.Module:   # noqa: ARG004 (always folded)
        return AheadOfTimeNetwork(model)


def onnx_metadata(path: Path) -> dict:
    """Network, class count and confidence threshold of the deployed model whose ONNX graph is `path`."""
    summary, weights = path.with_name("summary.json"), path.with_name("model.pt")
    if summary.is_file():
        try:
            metadata = json.loads(summary.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
            raise DataError(summary, f"not a readable summary.json ({error})") from error
        source = summary
    elif weights.is_file():
        metadata, source = {k: v for k, v in read_checkpoint(weights).items() if k != "model"}, weights
    else:
        raise DataError(path, "no summary.json or model.pt beside it to give the confidence threshold and class "
                              "count (stage export_model writes all three into models/deployed/)")
    missing = [key for key in METADATA_KEYS if not isinstance(metadata, dict) or key not in metadata]
    if missing:
        raise DataError(source, f"lacks {', '.join(missing)} (not written by stage export_model)")
    return metadata


class OnnxBackend:
    name = "onnx"

    def __init__(self, path: Path, threads: int | None = None, metadata: dict | None = None):
        import onnxruntime

        self.path = path
        self.metadata = metadata if metadata is not None else onnx_metadata(path)
        self.network, self.num_classes = str(self.metadata["network"]), int(self.metadata["num_classes"])
        self.threshold = confidence_threshold(path, self.metadata)
        check_class_count(path, self.num_classes)
        options = onnxruntime.SessionOptions()
        options.log_severity_level = 3          # errors only: no warnings on the terminal
        # no spinning: an idle pool that spins after each frame steals the cores the frame reader needs
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")
        if threads:
            options.intra_op_num_threads, options.inter_op_num_threads = threads, 1
        try:
            self.session = onnxruntime.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        except Exception as error:  # onnxruntime raises its own (pybind) exception types
            first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
            raise DataError(path, f"onnxruntime cannot load it as a model ({first})") from error
        inputs = [node.name for node in self.session.get_inputs()]
        outputs = [node.name for node in self.session.get_outputs()]
        if inputs != [INPUT_NAME] or outputs != list(OUTPUT_NAMES):
            raise DataError(path, f"not a deployed terrain model graph (inputs {inputs}, outputs {outputs}; expected "
                                  f"['{INPUT_NAME}'] -> {list(OUTPUT_NAMES)}: segmentation + roughness)")
        classes = self.session.get_outputs()[0].shape[1]
        if isinstance(classes, int) and classes != self.num_classes:
            raise DataError(path, f"the graph gives {classes} classes, its metadata says {self.num_classes}")
        logits, roughness = self.session.run(list(OUTPUT_NAMES), {INPUT_NAME: probe_image()})
        check_finite(path, {"the logits of a probe image": logits, "the roughness of a probe image": roughness})

    def predict(self, images: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        logits, roughness = self.session.run(list(OUTPUT_NAMES), {INPUT_NAME: images})
        return labels_from_logits(torch.from_numpy(logits), self.threshold).numpy(), roughness


def model_file(path: Path, backend: str) -> tuple[Path, str]:
    """(the file to load, the backend that runs it) for --model `path` and --backend `backend`."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend '{backend}': choose {', '.join(BACKENDS)}")
    if backend == "auto":
        backend = "onnx" if path.suffix.lower() == ".onnx" else "pytorch"
    wanted = ".onnx" if backend == "onnx" else ".pt"
    if path.suffix.lower() in (".onnx", ".pt") and path.suffix.lower() != wanted:
        sibling = path.with_name("model.onnx" if backend == "onnx" else "model.pt")
        if not sibling.is_file():
            raise DataError(path, f"--backend {backend} runs {sibling.name}, which is not beside it")
        path = sibling
    if path.is_dir():
        raise DataError(path, "is a folder: name the model file in it (model.pt, or model.onnx)")
    if not path.exists():
        raise DataError(path, "no such model file")
    check_regular_file(path)
    return path, backend


def open_backend(path: str | Path, backend: str = "auto", threads: int | None = None
                 ) -> PyTorchBackend | OnnxBackend:
    """The backend for --model `path` / --backend `backend`; one-line DataError for a file that is not
    a deployed model (not a checkpoint, another network or class count, a graph onnxruntime refuses)."""
    path, backend = model_file(Path(path), backend)
    if backend == "onnx":
        return OnnxBackend(path, threads)
    return {"compiled": CompiledBackend, "aot": AheadOfTimeBackend}.get(backend, PyTorchBackend).load(path)
