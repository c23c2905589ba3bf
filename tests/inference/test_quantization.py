"""int8 quantisation: src/deploy/quantize.py really quantises, and `python -m benchmarks.quantization`
scores eager, ONNX Runtime fp32 and int8 with the evaluate stage's code and applies the rule that an
int8 path is kept only where val mIoU drops by <= 1 point. Tiny untrained networks on a tiny terrain
split in tmp_path; no assertion on times."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch

from benchmarks import quantization
from src.core.config import as_params
from src.data.datasets import TerrainSegmentationDataset
from src.deploy.export import export_onnx
from src.deploy.quantize import edge_convolutions, quantize_int8
from src.evaluation.metrics import segmentation_scores
from src.evaluation.predictions import segmentation_confusions
from src.models import build_model
from src.models.trained import build_segmentation_network


def _arguments(workspace: Path, *extra: str) -> list[str]:
    return ["--params", str(workspace / "params.yaml"), "--terrain", str(workspace / "terrain"),
            "--models-dir", str(workspace / "models"), "--calibration", "2", "--runs", "1", "--warmup", "0",
            "--threads", "1", *extra]


def test_quantize_int8_writes_a_quantised_graph_that_stays_close(tmp_path, monkeypatch):
    working = tmp_path / "working"
    working.mkdir()
    monkeypatch.chdir(working)
    torch.manual_seed(0)
    model = build_model("enet", 6).eval()
    fp32 = export_onnx(model, tmp_path / "fp32.onnx", 32, 64)
    calibration = [torch.rand(1, 3, 32, 64).numpy() for _ in range(2)]
    int8 = quantize_int8(fp32, tmp_path / "int8.onnx", calibration)
    assert not list(working.iterdir()), "scratch files left in the working directory"
    operators = {node.op_type for node in onnx.load(str(int8)).graph.node}
    assert {"QuantizeLinear", "DequantizeLinear"} <= operators
    import onnxruntime

    def run(graph: Path) -> np.ndarray:
        session = onnxruntime.InferenceSession(str(graph), providers=["CPUExecutionProvider"])
        return session.run(None, {"image": calibration[0]})[0]

    reference, quantised = run(fp32), run(int8)
    assert quantised.shape == reference.shape
    assert 0 < np.abs(quantised - reference).max() < 0.5 * np.abs(reference).max()   # changed, but not noise


def test_the_edge_layers_are_the_convolutions_that_read_the_image_and_write_an_output(tmp_path):
    """Per-layer exclusion: the first convolution and each head (here the roughness branch's and the
    segmentation's last) stay fp32; every other convolution is quantised."""
    torch.manual_seed(0)
    fp32 = export_onnx(build_model("enet_roughness", 6).eval(), tmp_path / "fp32.onnx", 32, 64)
    graph = onnx.load(str(fp32)).graph
    edges = edge_convolutions(graph)
    by_name = {node.name: node for node in graph.node}
    assert len(edges) == len(set(edges)) >= 3          # the initial block's, the logits' and the roughness head's
    assert all(by_name[name].op_type in ("Conv", "ConvTranspose") for name in edges)
    first = [node.name for node in graph.node if "image" in node.input and node.op_type == "Conv"]
    assert set(first) <= set(edges)
    calibration = [torch.rand(1, 3, 32, 64).numpy()]
    int8 = onnx.load(str(quantize_int8(fp32, tmp_path / "int8.onnx", calibration, keep_edges_float=True))).graph
    weights = {initializer.name for initializer in int8.initializer}
    convolutions = [node for node in int8.node if node.op_type in ("Conv", "ConvTranspose")]
    float_weights = [node for node in convolutions if node.input[1] in weights]   # no DequantizeLinear before it
    assert len(float_weights) == len(edges) < len(convolutions)


def test_the_script_scores_four_variants_and_applies_the_one_point_rule(tiny_segmentation_workspace, smoke_params,
                                                                        tmp_path):
    workspace = tiny_segmentation_workspace
    output = tmp_path / "quantization.json"
    records = quantization.main(_arguments(workspace, "--out", str(output)))
    assert json.loads(output.read_text()) == json.loads(json.dumps(records))
    assert [record["model"] for record in records] == ["segnet", "enet"]
    val = TerrainSegmentationDataset(workspace / "terrain", "val")
    threshold = smoke_params["inference"]["confidence_threshold"]
    for record in records:
        assert record["val_images"] == 3 and record["calibration_images"] == 2 and record["size"] == "32x64"
        model = build_segmentation_network(record["model"], as_params(smoke_params).models)
        model.load_state_dict(torch.load(workspace / "models" / "seg" / record["model"] / "model.pt",
                                         weights_only=True)["model"])
        matrices, _ = segmentation_confusions(model, val, threshold)
        eager = record["scores"]["eager"]
        for mode in ("with_threshold", "without_threshold"):
            assert eager[mode]["mean_iou"] == pytest.approx(segmentation_scores(matrices[mode])["mean_iou"], abs=1e-6)
        fp32, int8, edges = (record["scores"][v]["without_threshold"]["mean_iou"]
                             for v in ("onnxruntime", "onnxruntime_int8", "onnxruntime_int8_edges_fp32"))
        assert fp32 == pytest.approx(eager["without_threshold"]["mean_iou"], abs=1e-3)
        assert record["int8_mean_iou_loss_points"] == pytest.approx(100 * (fp32 - int8), abs=0.01)
        assert record["int8_edges_fp32_mean_iou_loss_points"] == pytest.approx(100 * (fp32 - edges), abs=0.01)
        assert record["max_loss_points"] == 1.0
        kept = [v for v, loss in (("onnxruntime_int8", fp32 - int8), ("onnxruntime_int8_edges_fp32", fp32 - edges))
                if 100 * loss <= 1.0 + 1e-9]
        assert record["int8_kept"] == bool(kept) and (record["int8_variant"] in kept or record["int8_variant"] is None)
        assert set(record["times"]) == set(quantization.VARIANTS)
        assert "speedup_vs_eager" in record["times"]["onnxruntime_int8_edges_fp32"]
    ceiling = records[0]["int8_ceiling"]
    assert all(record["int8_ceiling"] == ceiling for record in records)          # once per run
    assert ceiling["fp32_ms"] > 0 and ceiling["int8_ms"] > 0 and ceiling["int8_speedup"] > 0
    assert set(ceiling["cpu_int8_instructions"]) <= set(quantization.INT8_INSTRUCTIONS)


def test_missing_weights_are_one_line_naming_the_file(tiny_segmentation_workspace, tmp_path, capsys):
    workspace = tiny_segmentation_workspace
    with pytest.raises(SystemExit) as error:
        quantization.main(_arguments(workspace, "--models", "enet", "--models-dir", str(tmp_path / "none"),
                                     "--out", str(tmp_path / "q.json")))
    assert error.value.code == 1
    assert capsys.readouterr().err == (f"error: benchmarks.quantization: {tmp_path / 'none/seg/enet/model.pt'}: "
                                       "missing (run the train_segmentation stage first: dvc repro "
                                       "train_segmentation)\n")
    assert not (tmp_path / "q.json").exists()
