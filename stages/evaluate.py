"""Stage evaluate (App. D.3): models/seg/{segnet,enet} on data/terrain/val and models/rough/<optimizer>-<loss>
on data/roughness/val -> metrics/segmentation.json (Fig. 2, Table B.3), metrics/roughness.json (Table B.4)
and evaluation/ (confusion matrices and sample predictions for the report). Their shapes: src/core/outputs.py."""

from __future__ import annotations

from src.core.config import Params
from src.core.stage import run_stage
from src.evaluation.run import Paths, evaluate, write_outputs


def stage(params: Params | dict, paths: Paths | None = None) -> None:
    paths = paths or Paths()
    results = evaluate(params, paths)
    write_outputs(results, paths)
    seg, rough = results.segmentation, results.roughness
    print(f"evaluate: wrote {paths.metrics}/segmentation.json, {paths.metrics}/roughness.json, {paths.evaluation}/")
    for network, modes in seg["models"].items():
        with_, without = modes["with_threshold"], modes["without_threshold"]
        print(f"evaluate: {network:8s} mIoU {with_['mean_iou']:.4f} (no threshold {without['mean_iou']:.4f}), "
              f"class-average accuracy {with_['class_average_accuracy']:.4f} "
              f"(no threshold {without['class_average_accuracy']:.4f}), {seg['val_images']} val images")
    if seg["absent_classes"]["count"]:
        print(f"evaluate: absent from the val ground truth: {seg['absent_classes']['names']}")
    base = rough["baseline"]
    for name, model in rough["models"].items():
        mark = " (selected)" if name == rough["selected"] else ""
        print(f"evaluate: {name:17s} RMSE {model['rmse']:.4f} cm vs mean baseline {base['rmse']:.4f}, "
              f"RMSLE {model['rmsle']:.4f} vs {base['rmsle']:.4f}, predicted "
              f"{model['predicted_range_cm']['min']:.3f}-{model['predicted_range_cm']['max']:.3f} cm{mark}")
    truth = rough["ground_truth_range_cm"]
    print(f"evaluate: roughness ground truth {truth['min']:.3f}-{truth['max']:.3f} cm over "
          f"{rough['valid_pixels']} valid pixels of {rough['val_patches']} val patches")


if __name__ == "__main__":
    run_stage("evaluate", stage)
