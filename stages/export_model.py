"""Stage export_model: models/rough/<optimizer>-<loss>/ -> models/deployed/{model.pt, model.onnx,
summary.json}, the model the robot runs (Fig. 1, Sec. V-B) for the `model`, `optimizer`, `loss`
selection (so `dvc exp run -S optimizer=adam` deploys another branch). The ONNX graph has BN merged
into the convolutions (App. A, Table A.1), takes any batch and image size, and is checked against
PyTorch on an input of export.check_size (the robot's 192x384 crop). The model's roughness threshold
for the CoM policy is calibrated here on data/roughness/val (src/robot/threshold.py) and stored in
the model's metadata, which the robot's tools read when robot.roughness_threshold_cm is null."""

from __future__ import annotations

import torch

from src.core import paths
from src.core.atomic import atomic_directory, write_json
from src.core.config import Params
from src.core.stage import run_stage
from src.data.datasets import RoughnessDataset
from src.deploy.deployed import assemble, save_deployed
from src.deploy.export import export_onnx, onnx_max_abs_diff
from src.evaluation.predictions import roughness_predictions
from src.models import fold_batchnorm
from src.robot import threshold

OUTPUT = paths.DEPLOYED


def export_model(params: Params) -> None:
    settings = params.export
    height, width = settings.check_size
    source = paths.roughness_model(params.optimizer, params.loss) / "model.pt"
    model, metadata = assemble(params, source)
    val = paths.ROUGHNESS / "val"
    predicted, truth, valid = roughness_predictions(model, RoughnessDataset(paths.ROUGHNESS, "val"))
    metadata["roughness_threshold"] = threshold.calibrate(predicted, truth, valid, params.robot.roughness_cut_cm,
                                                          val.as_posix())
    graph_model = fold_batchnorm(model) if settings.fold_batchnorm else model
    example = torch.rand(1, 3, height, width, generator=torch.Generator().manual_seed(params.seed))
    with torch.inference_mode():
        eager, graph_eager = model(example), graph_model(example)
    with atomic_directory(OUTPUT) as staging:
        save_deployed(staging / "model.pt", model, {**metadata, "source": source.as_posix()})
        export_onnx(graph_model, staging / "model.onnx", height, width, dynamic=True)
        onnx_error = onnx_max_abs_diff(graph_model, staging / "model.onnx", example)
        fold_error = {name: float((a - b).abs().max()) for name, a, b in
                      zip(("logits", "roughness"), eager, graph_eager, strict=True)}
        write_json(staging / "summary.json", {
            **metadata, "source": source.as_posix(), "onnx": {"fold_batchnorm": settings.fold_batchnorm,
                                                              "check_size": [height, width]},
            "max_abs_diff_onnx_vs_pytorch": {k: float(f"{v:.3g}") for k, v in onnx_error.items()},
            "max_abs_diff_folded_vs_eager": {k: float(f"{v:.3g}") for k, v in fold_error.items()}})
    print(f"export_model: wrote {OUTPUT}/model.pt and model.onnx ({metadata['network']} + {source.parent.name} "
          f"branch{', BN folded' if settings.fold_batchnorm else ''}); ONNX vs PyTorch at {height}x{width}: "
          + ", ".join(f"{k} {v:.1e}" for k, v in onnx_error.items()))
    calibration = metadata["roughness_threshold"]
    print(f"export_model: roughness threshold {calibration['threshold_cm']:g} cm on the model's output; of the val "
          f"pixels above the {calibration['cut_cm']:g} cm cut of the ground truth "
          f"{calibration['true_positive_rate']:.3f} are above it, of those below "
          f"{calibration['false_positive_rate']:.3f}")


if __name__ == "__main__":
    run_stage("export_model", export_model)
