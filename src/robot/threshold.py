"""The roughness threshold of the CoM policy, chosen on the val split instead of on a drive (Sec. V-C).

The study thresholds its model's output at 0.3 cm, and its footnote 2 allows rescaling that value
because a model's output range is its own (the study's predicted 0.05-1.4 cm for 0-3.7 cm of ground
truth). The rule here takes the study's 0.3 cm as what it means on the ground, and maps it onto this
model's output: the threshold is the predicted value that best separates the val pixels whose
ground-truth roughness is above the cut from those below it, by Youden's J (true-positive rate minus
false-positive rate, one point of the ROC curve). A drive never sees this choice being made."""

from __future__ import annotations

import numpy as np

from src.core.errors import DataError

RULE = "Youden's J on the val split: the predicted value that best separates ground truth above the cut from below"
DIGITS = 4          # the threshold's significant digits: short, and steady against last-bit changes of the output


def calibrate(predicted: np.ndarray, truth: np.ndarray, valid: np.ndarray, cut_cm: float,
              where: str = "the val split") -> dict:
    """The threshold t on `predicted` (cm) maximising TPR - FPR for "truth > cut_cm" over the valid
    pixels, with the medians it was chosen from and both rates at t; a pixel is rough when its
    prediction > t. Of equal J, the highest t; t is the midpoint between two predictions, rounded
    to DIGITS significant digits. DataError (naming `where`) when the cut leaves one side empty."""
    mask = np.asarray(valid, dtype=bool)
    scores = np.asarray(predicted, dtype=np.float64)[mask]
    above = np.asarray(truth, dtype=np.float64)[mask] > cut_cm
    positives = int(above.sum())
    negatives = int(above.size - positives)
    if positives == 0 or negatives == 0:
        side = "above" if positives == 0 else "at or below"
        raise DataError(where, f"no valid pixel has ground-truth roughness {side} {cut_cm:g} cm: the "
                               "threshold cannot be calibrated (set robot.roughness_threshold_cm)")
    order = np.argsort(-scores, kind="stable")
    ranked, hits = scores[order], above[order]
    last_of_value = np.append(ranked[1:] != ranked[:-1], True)      # cut only between distinct predictions
    true_positives = np.cumsum(hits, dtype=np.int64)[last_of_value]
    false_positives = np.cumsum(~hits, dtype=np.int64)[last_of_value]
    # J x positives x negatives, in integers: equal J compare equal, and the first maximum is the highest t
    best = int(np.argmax(true_positives * negatives - false_positives * positives))
    cut_values = ranked[last_of_value]
    lowest_kept = cut_values[best]
    below = cut_values[best + 1] if best + 1 < len(cut_values) else min(lowest_kept, 0.0) - 1.0
    threshold = float(f"{(lowest_kept + below) / 2:.{DIGITS}g}")
    predicted_rough = scores > threshold                             # the rates at the rounded threshold
    return {"rule": RULE, "cut_cm": float(cut_cm), "threshold_cm": threshold,
            "true_positive_rate": float(f"{predicted_rough[above].mean():.6g}"),
            "false_positive_rate": float(f"{predicted_rough[~above].mean():.6g}"),
            "pixels": int(above.size), "pixels_above_cut": positives,
            "predicted_median_cm": {"above_cut": float(f"{np.median(scores[above]):.6g}"),
                                    "below_cut": float(f"{np.median(scores[~above]):.6g}")}}
