"""The evaluate stage (App. D.3): every trained model on the whole val split, one confusion matrix
(segmentation, D.3.1) or one set of pixels (roughness, D.3.2) per model, and the metrics of both.

It writes metrics/segmentation.json, metrics/roughness.json and evaluation/ (confusion matrices,
sample predictions), deterministic (sorted keys, floats rounded to 6 decimals, no timestamps) and
atomic; their shapes are defined in src/core/outputs.py. Label 6 (unlabelled) is left out of the ground
truth; with the threshold a pixel whose top softmax probability is below it is predicted unlabelled
and counts as a miss of its true class. A class absent from the val ground truth has IoU / accuracy
null (undefined, not 0) and is left out of the means (Fig. 2, Table B.3)."""
