"""`python -m benchmarks.roughness_diagnosis`: its read-outs against hand-made cases, and one end-to-end
run on the smoke profile's patches with an untrained SegNet (schema and finiteness, never scores)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from benchmarks import roughness_diagnosis
from src.core.atomic import write_json
from src.core.config import load_params
from src.data.build_roughness import build_roughness_dataset
from src.models.trained import build_segmentation_network
from src.train.checkpoint import save_weights


def split_of(roughness: torch.Tensor, images: torch.Tensor | None = None) -> roughness_diagnosis.Split:
    count, height, width = roughness.shape
    if images is None:
        images = torch.rand(count, 3, height, width, generator=torch.Generator().manual_seed(0))
    return roughness_diagnosis.Split(images, roughness, torch.ones_like(roughness, dtype=torch.bool),
                                     torch.zeros(count, 2, height // 4, width // 4), [])


def test_a_target_linear_in_the_design_is_read_out_exactly():
    generator = torch.Generator().manual_seed(1)
    columns = torch.rand(6, 8, 8, 3, generator=generator)
    weights = torch.tensor([0.5, -0.2, 0.1])
    train, val = split_of(columns[:4] @ weights), split_of(columns[4:] @ weights)
    designs = {id(train): columns[:4], id(val): columns[4:]}
    ratio = roughness_diagnosis.linear_readout(lambda split: designs[id(split)], train, val, baseline=1.0)
    assert ratio == pytest.approx(0.0, abs=1e-6)   # float32 columns


def test_patches_are_grouped_by_their_mean_roughness_in_rising_order():
    means = torch.tensor([0.3, 0.1, 0.8, 0.5, 0.2, 0.7, 0.4, 0.6, 0.9, 0.05, 0.15, 0.25, 0.35, 0.45, 0.55, 0.65])
    split = split_of(means[:, None, None].expand(-1, 8, 8).clone())
    groups = roughness_diagnosis.detail_by_roughness(split)
    assert len(groups) == roughness_diagnosis.GROUPS
    sorted_means = np.sort(means.numpy())
    expected = [round(float(pair.mean()), 4) for pair in np.array_split(sorted_means, roughness_diagnosis.GROUPS)]
    assert [group["roughness_cm"] for group in groups] == expected


def test_one_run_on_the_smoke_patches_measures_every_variant(tmp_path, raw_root, smoke_settings, capsys):
    data = tmp_path / "roughness"
    write_json(data / "stats.json", build_roughness_dataset(str(raw_root / "geomat"), smoke_settings.roughness, data))
    params = load_params(roughness_diagnosis.REPOSITORY / "params.yaml")
    weights = tmp_path / "segnet.pt"
    torch.manual_seed(0)
    save_weights(weights, build_segmentation_network("segnet", params.models))
    out = tmp_path / "diagnosis.json"
    roughness_diagnosis.main(["--data", str(data), "--weights", str(weights), "--epochs", "1", "--out", str(out)])
    result = json.loads(out.read_text())
    assert [row["name"] for row in result["branch"]] == [v.name for v in roughness_diagnosis.VARIANTS]
    assert len(result["detail_by_roughness"]) == roughness_diagnosis.GROUPS
    numbers = [row[key] for row in result["branch"] for key in ("val_vs_baseline", "range_ratio", "train_vs_spread")]
    numbers += list(result["linear_readout_vs_baseline"].values())
    assert all(math.isfinite(value) and value >= 0 for value in numbers)
    assert "| deployed settings, no augmentation |" in capsys.readouterr().out
