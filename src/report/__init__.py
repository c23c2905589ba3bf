"""The report stage's library: reads what the stages wrote, sets every table of the study
beside the thesis's values, redraws its figures, and renders one self-contained HTML page."""

from src.report.render import build_report

__all__ = ["build_report"]
