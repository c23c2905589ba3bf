"""The held-out camera split in the report: SegNet and ENet on photos from another camera beside their
validation scores (the study's test of generalisation on "images collected from mobile RGB cameras",
Sec. IV-A.1, IV-B.1), and over the seeds of experiment `networks`."""

from __future__ import annotations

from src.core import paths
from src.report import thesis
from src.report.cells import Table, derived, label, ours
from src.report.experiments import over_seeds, seeds_note
from src.report.inputs import CAMERA_METRICS, SEGMENTATION_METRICS, ReportInputs

SYNTHESIZED = ("The embedded default's split (stage synthesize_camera): scenes of its own, none of the training or "
               "validation sets', seen from a camera tilted towards the ground, with another white balance and "
               "exposure, blur, noise and strong JPEG compression, in 4:3 photos that the networks see resized to "
               "their input. It is never used to train or to pick an epoch.")
SCORES = (("mean_iou", "mean IoU"), ("class_average_accuracy", "class-average accuracy"),
          ("pixel_accuracy", "pixel accuracy"))


def camera_split(inputs: ReportInputs) -> Table:
    """Each network's val and camera-split scores, the drop from one to the other, and over the seeds."""
    camera, threshold = inputs.camera, inputs.camera["threshold"]
    rows = []
    for network in inputs.networks:
        name = thesis.NETWORK_TITLES.get(network, network)
        for key, title in SCORES:
            val = ours(inputs.segmentation, SEGMENTATION_METRICS, f"models.{network}.without_threshold.{key}")
            seen = ours(camera, CAMERA_METRICS, f"models.{network}.without_threshold.{key}")
            drop = None if val.value is None or seen.value is None else seen.value - val.value
            rows.append([label(name), label(title), val, seen, derived(drop, 4, "camera split − validation set"),
                         ours(camera, CAMERA_METRICS, f"models.{network}.with_threshold.{key}"),
                         over_seeds(inputs, "networks", {"model": network}, f"camera_{key}")
                         if key != "pixel_accuracy" else label("—")])
    left_out = camera["left_out_files"]
    notes = [f"{camera['photos']} photos from {camera['root']} (data.camera_root), "
             f"{camera['labelled_pixels']} labelled pixels; "
             + (f"{left_out} file(s) without their pair, or of another kind, were left out." if left_out
                else "every file had its pair."),
             SYNTHESIZED if camera["root"] == paths.CAMERA.as_posix() else
             "Labelled photos of your own (data.camera_root), never used to train or to pick an epoch.",
             f"Without the confidence rule; the second-to-last column with it (max softmax < {threshold:g} → "
             "unlabelled). The thesis shows its camera images only as examples (Fig. 4, Fig. 8): no number to "
             "set beside ours.", seeds_note(inputs, "networks"),
             f"Absent from the camera split's ground truth: {camera['absent_classes']['names']}."
             if camera["absent_classes"]["count"] else "Every class occurs in the camera split's ground truth."]
    return Table("camera-split", "SegNet and ENet on the held-out camera split", "Sec. IV-A.1, IV-B.1",
                 f"stage evaluate_camera → {CAMERA_METRICS}; validation: stage evaluate → {SEGMENTATION_METRICS}",
                 ("network", "metric", "validation set", "camera split", "camera − validation",
                  f"camera split, confidence ≥ {threshold:g}", "camera split over the seeds"), rows, notes)
