"""The deployed model the inference tests run: built once per test module."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from src.atomic import write_json
from src.config import as_params
from src.models import fold_batchnorm
from src.models.deployed import build_deployed, deployed_metadata, save_deployed
from src.models.export import export_onnx


@pytest.fixture(scope="module")
def deployed(tmp_path_factory, smoke_params) -> Path:
    """models/deployed/ as stage export_model writes it: model.pt, model.onnx (BN folded, dynamic), summary.json."""
    root = tmp_path_factory.mktemp("deployed")
    metadata = deployed_metadata(as_params(smoke_params))
    torch.manual_seed(0)
    model = build_deployed(metadata).eval()
    save_deployed(root / "model.pt", model, metadata)
    export_onnx(fold_batchnorm(model), root / "model.onnx", 48, 96, dynamic=True)
    write_json(root / "summary.json", metadata)
    return root
