"""The evaluate stage (App. D.3): every trained model on the whole val split, one confusion matrix
(segmentation, D.3.1) or one set of pixels (roughness, D.3.2) per model.

Outputs (deterministic: sorted keys, floats rounded to 6 decimals, no timestamps; written atomically):

metrics/segmentation.json (DVC metrics: nested dicts of numbers, strings and nulls, no lists)::

    {"threshold": 0.4, "val_images": int, "labelled_pixels": int,
     "models": {"segnet" | "enet": {"with_threshold" | "without_threshold": {
         "mean_iou": float|null, "class_average_accuracy": float|null, "pixel_accuracy": float|null,
         "iou": {class: float|null}, "class_accuracy": {class: float|null}}}},
     "absent_classes": {"count": int, "names": "comma list or ''", "note": str}}

  Label 6 (unlabelled) is left out of the ground truth; with the threshold a pixel whose top softmax
  probability is < threshold is predicted unlabelled and counts as a miss of its true class. A class
  absent from the val ground truth has IoU / accuracy null (undefined, not 0) and is left out of the
  means (Fig. 2, Table B.3).

metrics/roughness.json (DVC metrics, RMSE / RMSLE in cm over the valid pixels, Table B.4)::

    {"val_patches": int, "valid_pixels": int, "ground_truth_range_cm": {"min", "max"},
     "baseline": {"mean_cm", "rmse", "rmsle"}, "selected": "<optimizer>-<loss>",
     "models": {"<optimizer>-<loss>": {"optimizer", "loss", "rmse", "rmsle", "predicted_range_cm": {"min", "max"}}}}

evaluation/ (one atomic folder, for the report):
  confusion_matrices.json  {"classes": [6 names], "columns": [6 names, "unlabelled"],
                            "models": {net: {"with_threshold" | "without_threshold": 6x7 int rows}}}
                           rows = true class, columns = predicted class, the last = made unlabelled
  segmentation_samples.npz names (str), images (n,H,W,3 uint8), truth (n,H,W uint8, 0..6),
                           predicted_<net> (n,H,W uint8, with the threshold, 6 = unlabelled)
  roughness_samples.npz    names (str), images (n,h,w,3 uint8), truth (n,h,w float32 cm), valid (bool),
                           predicted_<optimizer>-<loss> (n,h,w float32 cm)
  The samples are the first `evaluate.samples` of the val split in sorted name order.
"""
