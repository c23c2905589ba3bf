"""Stage compare_init (Fig. C.2): one network fine-tuned from each initial weights file, over seeds
-> models/init/ (src/train/compare_init.py)."""

from __future__ import annotations

from src.core.stage import run_stage
from src.train.compare_init import compare_init

if __name__ == "__main__":
    run_stage("compare_init", compare_init)
