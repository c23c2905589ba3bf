"""The deployed model the inference tests run: built once per test module."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from src.core.atomic import write_json
from src.core.config import as_params
from src.deploy.deployed import build_deployed, deployed_metadata, save_deployed
from src.deploy.export import export_onnx
from src.models import fold_batchnorm


@pytest.fixture(scope="module")
def deployed(tmp_path_factory, smoke_params) -> Path:
    """models/deployed/ as stage export_model writes it: model.pt, model.onnx (BN folded, dynamic), summary.json."""
    root = tmp_path_factory.mktemp("deployed")
    metadata = deployed_metadata(as_params(smoke_params))
    metadata["roughness_threshold"] = {          # export_model's calibration (src/robot/threshold.py), at 0.3 cm
        "rule": "Youden", "cut_cm": 0.3, "threshold_cm": 0.3, "true_positive_rate": 0.8, "false_positive_rate": 0.1,
        "pixels": 1000, "pixels_above_cut": 100, "predicted_median_cm": {"above_cut": 0.4, "below_cut": 0.1}}
    torch.manual_seed(0)
    model = build_deployed(metadata).eval()
    save_deployed(root / "model.pt", model, metadata)
    export_onnx(fold_batchnorm(model), root / "model.onnx", 48, 96, dynamic=True)
    write_json(root / "summary.json", metadata)
    return root
