"""ONNX export of the study's networks for the robot (Sec. V-B), batch norm optionally folded (App. A).

    python -m src.deploy.export --model segnet --out segnet.onnx [--num-classes 6] [--width 1.0]
        [--size 256x512 | --height 256 --width-px 512] [--checkpoint ckpt.pt] [--fold] [--dynamic]

docs/networks.md, "BN folding and ONNX export", has the details.
"""

from __future__ import annotations

import argparse
import os
import secrets
import warnings
from pathlib import Path

import numpy as np
import onnx
import torch
from onnx import helper, numpy_helper
from torch import nn

from src.core.errors import ArgumentParser, add_debug_flag, one_line_errors
from src.models.fold import fold_batchnorm
from src.models.terrain_model import TerrainModel
from src.models.weights import load_weights
from src.sizes import parse_size

INPUT_NAME = "image"
DEFAULT_SIZE = (256, 512)  # the study's input size (Table B.1); the robot feeds a 192x384 bottom crop (Sec. V.B)
WIDTH_MODELS = ("segnet", "fcn8s", "segnet_roughness")  # the networks with a width multiplier


def output_names(model: nn.Module) -> list[str]:
    """The graph's output names: "logits", plus "roughness" for a TerrainModel."""
    return ["logits", "roughness"] if isinstance(model, TerrainModel) else ["logits"]


def _dynamic_axes(names: list[str]) -> dict[str, dict[int, str]]:
    axes = {INPUT_NAME: {0: "batch", 2: "height", 3: "width"}, "logits": {0: "batch", 2: "height", 3: "width"}}
    if "roughness" in names:
        axes["roughness"] = {0: "batch", 1: "height", 2: "width"}  # (N, H, W)
    return axes


def _dynamic_shapes() -> tuple[dict[int, torch.export.Dim], ...]:
    return ({0: torch.export.Dim("batch"), 2: torch.export.Dim("height"), 3: torch.export.Dim("width")},)


def export_onnx(model: nn.Module, path: str | Path, height: int, width: int, opset: int | None = None,
                dynamic: bool = False, *, batch: int = 1, channels: int = 3, dynamo: bool = False) -> Path:
    """Export `model` in eval mode with a (batch, channels, height, width) example (RGB: channels 3)
    to the ONNX file `path`.

    Input "image"; outputs "logits" (N, classes, H, W) and, for a TerrainModel, "roughness"
    (N, H, W). `opset` None takes the exporter's default. `dynamic` makes batch, height and width
    dynamic (all networks with the default exporter; see the module docstring for `dynamo`).
    The file is written to a temporary name beside `path`, checked with onnx.checker and only then
    moved into place, so `path` is never left half-written. The model's train/eval mode is restored."""
    if min(batch, channels, height, width) < 1:
        raise ValueError(f"the example shape must be positive, got {(batch, channels, height, width)}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = output_names(model)
    parameter = next(model.parameters(), None)
    device = parameter.device if parameter is not None else torch.device("cpu")
    example = torch.randn(batch, channels, height, width, device=device)
    # a unique name beside the target, created by the exporter (so the usual umask applies)
    temporary = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    was_training = model.training
    model.eval()
    try:
        with torch.no_grad(), warnings.catch_warnings():
            # the TorchScript exporter is chosen knowingly (module docstring): silence its deprecation notice
            warnings.filterwarnings("ignore", category=DeprecationWarning, module=r"torch\.onnx")
            warnings.filterwarnings("ignore", message=r".*legacy TorchScript-based ONNX export.*")
            warnings.filterwarnings("ignore", message=r"Constant folding - Only steps=1", category=UserWarning)
            if dynamo:
                torch.onnx.export(model, (example,), temporary, input_names=[INPUT_NAME], output_names=names,
                                  opset_version=opset, dynamo=True, external_data=False, verbose=False,
                                  dynamic_shapes=_dynamic_shapes() if dynamic else None)
            else:
                torch.onnx.export(model, (example,), temporary, input_names=[INPUT_NAME], output_names=names,
                                  opset_version=opset, dynamo=False,
                                  dynamic_axes=_dynamic_axes(names) if dynamic else None)
        proto = onnx.load(str(temporary))
        if compact_uniform_constants(proto.graph):
            onnx.save(proto, str(temporary))
        del proto
        onnx.checker.check_model(str(temporary), full_check=True)
        os.replace(temporary, path)
    finally:
        model.train(was_training)
        temporary.unlink(missing_ok=True)
    return path


def compact_uniform_constants(graph: onnx.GraphProto, min_elements: int = 1024) -> int:
    """Turn every Constant node that holds a large tensor of one repeated value into a
    ConstantOfShape node (same output, same values); returns how many were changed.

    With a fixed input size the TorchScript exporter writes the zero canvases of `unpool` out in
    full (a SegNet at 256x512 would carry about 60 MB of zeros); weights (initializers) stay as they are."""
    nodes: list[onnx.NodeProto] = []
    changed = 0
    for node in graph.node:
        values = None
        if node.op_type == "Constant" and node.domain in ("", "ai.onnx"):
            tensor = next((a.t for a in node.attribute if a.name == "value" and a.type == onnx.AttributeProto.TENSOR),
                          None)
            values = numpy_helper.to_array(tensor) if tensor is not None else None
        if values is None or values.size < min_elements or not (values == values.flat[0]).all():
            nodes.append(node)
            continue
        shape_name = f"{node.output[0]}_shape"
        nodes.append(helper.make_node("Constant", [], [shape_name], name=f"{node.name}_shape",
                                      value=numpy_helper.from_array(np.array(values.shape, dtype=np.int64))))
        nodes.append(helper.make_node("ConstantOfShape", [shape_name], list(node.output), name=node.name,
                                      value=numpy_helper.from_array(values.reshape(-1)[:1].copy())))
        changed += 1
    if changed:
        del graph.node[:]
        graph.node.extend(nodes)
    return changed


def onnx_differences(model: nn.Module, path: str | Path, images: torch.Tensor) -> dict[str, torch.Tensor]:
    """Run the exported graph once with onnxruntime (CPU) on `images` and compare with the model in
    eval mode: the abs difference per output name (a tensor shaped like the output)."""
    import onnxruntime

    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    onnx_outputs = session.run(None, {INPUT_NAME: images.detach().cpu().numpy()})
    was_training = model.training
    model.eval()
    try:
        parameter = next(model.parameters(), None)
        device = parameter.device if parameter is not None else torch.device("cpu")
        with torch.no_grad():
            reference = model(images.to(device))
    finally:
        model.train(was_training)
    reference = reference if isinstance(reference, tuple) else (reference,)
    names = [output.name for output in session.get_outputs()]
    if len(names) != len(reference):
        raise ValueError(f"{path}: {len(names)} outputs, the model gives {len(reference)}")
    return {name: (torch.from_numpy(got) - expected.cpu()).abs()
            for name, got, expected in zip(names, onnx_outputs, reference, strict=True)}


def onnx_max_abs_diff(model: nn.Module, path: str | Path, images: torch.Tensor) -> dict[str, float]:
    """The max abs difference per output between onnxruntime and PyTorch on `images`."""
    return {name: float(difference.max()) for name, difference in onnx_differences(model, path, images).items()}


def _parser() -> argparse.ArgumentParser:
    from src.models import MODEL_NAMES

    parser = ArgumentParser(prog="python -m src.deploy.export", description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", required=True, choices=MODEL_NAMES)
    parser.add_argument("--out", required=True, type=Path, help="the .onnx file to write")
    parser.add_argument("--num-classes", type=int, default=6, help="terrain classes (Table D.1: 6 + unlabelled)")
    parser.add_argument("--width", type=float, default=None, help="channel width multiplier (segnet, fcn8s)")
    parser.add_argument("--size", type=parse_size, default=None, help="HEIGHTxWIDTH of the example input")
    parser.add_argument("--height", type=int, default=None, help="example height (with --width-px)")
    parser.add_argument("--width-px", type=int, default=None, help="example width in pixels (with --height)")
    parser.add_argument("--checkpoint", type=Path, default=None, help="state dict or {'model': state dict}")
    parser.add_argument("--fold", action="store_true", help="merge batch norm into the convolutions first (App. A)")
    parser.add_argument("--dynamic", action="store_true", help="dynamic batch, height and width")
    parser.add_argument("--opset", type=int, default=None, help="ONNX opset (default: the exporter's)")
    parser.add_argument("--dynamo", action="store_true", help="use the torch.export-based exporter")
    add_debug_flag(parser)
    return parser


def main(argv: list[str] | None = None) -> None:
    """Build the model, optionally load a checkpoint and fold BN, export, and print one line: the
    file written, its size and the max abs difference to PyTorch on a random input (onnxruntime)."""
    from src.models import build_model

    parser = _parser()
    args = parser.parse_args(argv)
    if args.size is not None and (args.height is not None or args.width_px is not None):
        parser.error("give either --size or --height/--width-px, not both")
    if (args.height is None) != (args.width_px is None):
        parser.error("--height and --width-px go together")
    height, width = args.size or ((args.height, args.width_px) if args.height is not None else DEFAULT_SIZE)
    if height < 1 or width < 1:
        parser.error(f"the size must be positive, got {height}x{width}")
    if args.width is not None and args.model not in WIDTH_MODELS:
        parser.error(f"--width does not apply to {args.model}")
    keywords = {"width": args.width} if args.width is not None else {}
    try:
        model = build_model(args.model, args.num_classes, **keywords)
    except ValueError as error:
        parser.error(str(error))
    with one_line_errors("export"):
        if args.checkpoint is not None:
            load_weights(args.checkpoint, model, args.model)
        model.eval()
        if args.fold:
            model = fold_batchnorm(model)
        path = export_onnx(model, args.out, height, width, opset=args.opset, dynamic=args.dynamic, dynamo=args.dynamo)
    differences = onnx_differences(model, path, torch.randn(1, 3, height, width))
    megabytes = path.stat().st_size / 2**20
    shown = ", ".join(f"{name} {float(difference.max()):.2e} ({float((difference > 1e-4).float().mean()):.4%} > 1e-4)"
                      for name, difference in differences.items())
    print(f"wrote {path} ({args.model}{', BN folded' if args.fold else ''}, {height}x{width}"
          f"{', dynamic' if args.dynamic else ''}): {megabytes:.2f} MB, max abs diff to PyTorch {shown}")


if __name__ == "__main__":
    main()
