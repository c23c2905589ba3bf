"""ONNX export (src/deploy/export.py): onnxruntime parity for every network, before and after BN
folding, on batch 2 (where a wrong pooling-index convention would show), with dynamic shapes, the
unpool scatter alone on a hand-made input, and the CLI end to end."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import onnx
import onnxruntime
import pytest
import torch
from torch import nn

from src.deploy.export import export_onnx, main, onnx_max_abs_diff
from src.inference.timing import randomise_batchnorm
from src.models.enet import ENet
from src.models.fcn8s import FCN8s
from src.models.fold import fold_batchnorm
from src.models.layers import max_pool_with_indices, unpool
from src.models.segnet import SegNet
from src.models.terrain_model import TerrainModel

ROOT = Path(__file__).resolve().parents[2]
TOLERANCE = 1e-4

FACTORIES = {
    "segnet": lambda: SegNet(6, width=0.125),
    "fcn8s": lambda: FCN8s(6, width=0.125),
    "enet": lambda: ENet(6),
    "segnet_roughness": lambda: TerrainModel(SegNet(6, width=0.125)),
    "enet_roughness": lambda: TerrainModel(ENet(6)),
}
WITH_INDICES = ("segnet", "enet", "segnet_roughness", "enet_roughness")


def make_model(name: str, seed: int = 0) -> nn.Module:
    """A small network in eval mode whose BN layers hold non-trivial statistics and affine
    parameters (so folding changes real numbers), and whose roughness output is not all zero."""
    torch.manual_seed(seed)
    model = FACTORIES[name]()
    with torch.no_grad():
        randomise_batchnorm(model, seed)
    model.eval()
    if isinstance(model, TerrainModel):
        # centre the last convolution on a sample (cloned: the in-place ReLU follows) so that about half
        # of the roughness passes the final ReLU
        head = model.roughness.head[0]
        seen = []
        hook = head.register_forward_hook(lambda module, inputs, output: seen.append(output.clone()))
        with torch.no_grad():
            model(images(1, 3, 64, 96, seed=seed + 100))
            head.bias -= seen[0].median()
        hook.remove()
    return model


def images(*shape: int, seed: int = 1) -> torch.Tensor:
    return torch.randn(*shape, generator=torch.Generator().manual_seed(seed))


def node_types(path: Path) -> set[str]:
    return {node.op_type for node in onnx.load(str(path)).graph.node}


@pytest.mark.parametrize("fold", [False, True], ids=["plain", "folded"])
@pytest.mark.parametrize("name", list(FACTORIES))
def test_onnxruntime_parity(name, fold, tmp_path):
    original = make_model(name)
    model = fold_batchnorm(original) if fold else original
    path = export_onnx(model, tmp_path / f"{name}.onnx", 64, 96)
    graph = onnx.load(str(path)).graph
    expected_outputs = ["logits", "roughness"] if name.endswith("_roughness") else ["logits"]
    assert [value.name for value in graph.input] == ["image"]
    assert [value.name for value in graph.output] == expected_outputs
    assert "ScatterElements" in node_types(path) or name == "fcn8s"
    x = images(1, 3, 64, 96)
    differences = onnx_max_abs_diff(model, path, x)
    assert set(differences) == set(expected_outputs)
    assert max(differences.values()) < TOLERANCE, differences
    if fold:
        # the deployed graph against the model as trained, BN and all (the TorchScript exporter fuses
        # conv + BN by itself, so a BN-free graph alone would not show that folding is right)
        assert max(onnx_max_abs_diff(original, path, x).values()) < TOLERANCE
    if name.endswith("_roughness"):
        with torch.no_grad():
            roughness = original(x)[1]
        assert 0.2 < (roughness > 0).float().mean() < 0.8, "roughness output (almost) constant"


@pytest.mark.parametrize("name", WITH_INDICES)
def test_batch_of_two_with_odd_size(name, tmp_path):
    """Batch 2 with a fixed-batch graph and an odd size: ONNX MaxPool numbers indices over the whole
    tensor, PyTorch per (n, c) plane; a graph that kept the ONNX numbering would scatter out of range
    (or into the wrong image) here."""
    model = make_model(name, seed=3)
    path = export_onnx(model, tmp_path / f"{name}.onnx", 50, 70, batch=2)
    shape = onnx.load(str(path)).graph.input[0].type.tensor_type.shape
    assert [dim.dim_value for dim in shape.dim] == [2, 3, 50, 70]
    x = images(2, 3, 50, 70, seed=4)
    assert max(onnx_max_abs_diff(model, path, x).values()) < TOLERANCE


@pytest.mark.parametrize("name", ["fcn8s", "segnet_roughness", "enet_roughness"])
def test_dynamic_batch_and_size(name, tmp_path):
    model = fold_batchnorm(make_model(name, seed=5))
    path = export_onnx(model, tmp_path / f"{name}.onnx", 64, 96, dynamic=True)
    graph = onnx.load(str(path)).graph
    assert [dim.dim_param for dim in graph.input[0].type.tensor_type.shape.dim] == ["batch", "", "height", "width"]
    for shape in [(2, 3, 50, 70), (3, 3, 32, 48)]:
        assert max(onnx_max_abs_diff(model, path, images(*shape, seed=6)).values()) < TOLERANCE


def test_static_graph_holds_no_zero_canvases(tmp_path):
    """With a fixed size the exporter writes unpool's zero canvases out as constants; export_onnx
    turns them back into ConstantOfShape, so the file is about the size of the weights."""
    model = make_model("segnet_roughness")
    path = export_onnx(model, tmp_path / "segnet.onnx", 128, 192)
    graph = onnx.load(str(path)).graph
    largest = max(onnx.numpy_helper.to_array(node.attribute[0].t).size for node in graph.node
                  if node.op_type == "Constant")
    assert largest < 1024 and "ConstantOfShape" in node_types(path)
    weight_bytes = sum(tensor.numel() * 4 for tensor in model.state_dict().values() if tensor.is_floating_point())
    assert path.stat().st_size < 1.05 * weight_bytes + 100_000
    assert max(onnx_max_abs_diff(model, path, images(1, 3, 128, 192)).values()) < TOLERANCE


class PoolUnpool(nn.Module):
    """Pool with indices, then unpool them: the maxima back in place, zeros elsewhere."""

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        values, indices = max_pool_with_indices(x)
        return unpool(values, indices, (x.shape[-2], x.shape[-1])), indices


def hand_made_input() -> tuple[torch.Tensor, torch.Tensor]:
    """1x2x4x4: small negative background, one chosen maximum per 2x2 cell, different positions in
    the two channels; and the unpooling that the module must give (the maxima, zeros elsewhere)."""
    x = -0.01 * torch.arange(32, dtype=torch.float32).reshape(1, 2, 4, 4) - 1.0
    maxima = {0: [(0, 0), (1, 3), (3, 1), (2, 2)], 1: [(1, 1), (0, 2), (2, 0), (3, 3)]}
    expected = torch.zeros_like(x)
    for channel, positions in maxima.items():
        for number, (row, column) in enumerate(positions):
            x[0, channel, row, column] = expected[0, channel, row, column] = 1.0 + number + 10 * channel
    return x, expected


@pytest.mark.filterwarnings("ignore::FutureWarning")  # torch.export-internal pytree notice
@pytest.mark.parametrize("dynamo", [False, True], ids=["torchscript", "dynamo"])
def test_unpool_alone_on_a_hand_made_input(dynamo, tmp_path):
    x, expected = hand_made_input()
    module = PoolUnpool().eval()
    with torch.no_grad():
        torch_out, torch_indices = module(x)
    assert torch.equal(torch_out, expected)
    # per-plane indices: the second channel's lie in 0..15 like the first one's
    assert torch_indices[0, 1].flatten().tolist() == [5, 2, 8, 15]
    path = export_onnx(module, tmp_path / "unpool.onnx", 4, 4, batch=2, channels=2, dynamo=dynamo)
    batch = torch.cat([x, x.flip(-1)])  # the second image: maxima mirrored, indices of another plane
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    onnx_out, onnx_indices = session.run(None, {"image": batch.numpy()})
    with torch.no_grad():
        reference, reference_indices = module(batch)
    assert np.array_equal(onnx_out, reference.numpy())
    assert np.array_equal(onnx_out[0], expected[0].numpy())
    assert np.array_equal(onnx_out[1], expected[0].flip(-1).numpy())
    assert np.array_equal(onnx_indices, reference_indices.numpy())


def test_failed_export_leaves_the_old_file_and_no_temporary(tmp_path):
    class Broken(nn.Module):
        def __init__(self):
            super().__init__()
            self.conv = nn.Conv2d(3, 2, 1)

        def forward(self, x):
            raise RuntimeError("broken on purpose")

    target = tmp_path / "model.onnx"
    target.write_bytes(b"previous")
    model = Broken().train()
    with pytest.raises(RuntimeError, match="on purpose"):
        export_onnx(model, target, 8, 8)
    assert target.read_bytes() == b"previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.onnx"]
    assert model.training, "the model's mode must be restored"


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "src.deploy.export", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=120, check=False)


def test_cli_exports_a_checkpoint(tmp_path):
    trained = make_model("segnet", seed=7)
    checkpoint = tmp_path / "segnet.pt"
    torch.save({"model": trained.state_dict(), "epoch": 3}, checkpoint)
    out = tmp_path / "out" / "segnet.onnx"
    result = run_cli("--model", "segnet", "--width", "0.125", "--num-classes", "6", "--size", "50x70",
                     "--checkpoint", str(checkpoint), "--fold", "--out", str(out))
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    assert len(lines) == 1 and str(out) in lines[0] and "MB" in lines[0] and "max abs diff" in lines[0]
    # the written graph carries the checkpoint's weights
    assert max(onnx_max_abs_diff(trained, out, images(1, 3, 50, 70)).values()) < TOLERANCE


def test_cli_rejects_a_checkpoint_of_another_class_count(tmp_path):
    checkpoint = tmp_path / "seven_classes.pt"
    torch.save(SegNet(7, width=0.125).state_dict(), checkpoint)
    out = tmp_path / "segnet.onnx"
    result = run_cli("--model", "segnet", "--width", "0.125", "--height", "50", "--width-px", "70",
                     "--checkpoint", str(checkpoint), "--out", str(out))
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert str(checkpoint) in lines[0] and "Traceback" not in result.stderr
    assert not out.exists()


@pytest.mark.parametrize("args", [
    ["--model", "enet", "--width", "0.5"],
    ["--model", "segnet", "--size", "64x96", "--height", "64", "--width-px", "96"],
    ["--model", "segnet", "--height", "64"],
    ["--model", "segnet", "--size", "64by96"],
])
def test_cli_usage_errors(args, tmp_path, capsys):
    with pytest.raises(SystemExit) as stopped:
        main([*args, "--out", str(tmp_path / "x.onnx")])
    assert stopped.value.code == 2
    assert not (tmp_path / "x.onnx").exists()
