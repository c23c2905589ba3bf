"""Which epoch's weights a training keeps, fixed before it runs: `best_val`, the epoch of the best
validation score (highest val mean IoU for segmentation, lowest val RMSE for roughness; the earliest
of a tie), or `last`. The same rule picks the weights of the pipeline's models and of every
experiment point, and their reported scores are that epoch's (docs/training.md, "Which epoch is kept")."""

from __future__ import annotations

import math
from dataclasses import dataclass

from src.core.config.training import CHECKPOINT_RULES, RANKING


@dataclass(frozen=True)
class CheckpointRule:
    """A rule (CHECKPOINT_RULES) and the history column it ranks the epochs by."""

    name: str
    metric: str
    higher_is_better: bool

    def __post_init__(self) -> None:
        if self.name not in CHECKPOINT_RULES:
            raise ValueError(f"checkpoint_rule must be one of {', '.join(CHECKPOINT_RULES)}, got {self.name!r}")

    def selected(self, history: list[dict]) -> int:
        """The position in `history` (one record per epoch) of the epoch whose weights are kept."""
        if not history:
            raise ValueError("empty history: no epoch was trained")
        if self.name == "last":
            return len(history) - 1
        sign = 1.0 if self.higher_is_better else -1.0
        scores = [sign * float(record[self.metric]) for record in history]
        scores = [-math.inf if math.isnan(score) else score for score in scores]     # NaN: never the best
        return scores.index(max(scores))


def checkpoint_rule(training: str, name: str) -> CheckpointRule:
    """The rule `name` (a training's `checkpoint_rule` setting) for `training`, a key of RANKING."""
    metric, higher_is_better = RANKING[training]
    return CheckpointRule(name, metric, higher_is_better)
