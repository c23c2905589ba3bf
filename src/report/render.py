"""The report as one self-contained HTML page: the inputs read and checked, the tables and figures
built, the Jinja2 template rendered with autoescaping (every string from a dataset is escaped)."""

from __future__ import annotations

from datetime import datetime, timezone
from pathlib import Path

from jinja2 import Environment, FileSystemLoader, StrictUndefined

from src.core import paths
from src.core.config import Params
from src.report.convergence import convergence_table
from src.report.experiment_curves import experiment_curve_figures, init_figures
from src.report.experiments import all_experiment_tables
from src.report.figures import all_figures
from src.report.inputs import load_inputs
from src.report.lineage import load_lineage
from src.report.performance import performance_tables
from src.report.provenance import RERUN, provenance
from src.report.reference import reference_table
from src.report.study_settings import study_settings_table
from src.report.tables import all_tables

TEMPLATES = Path(__file__).resolve().parent / "templates"
TEMPLATE = "report.html.j2"
REPORT = paths.REPORT.as_posix()
SKIPPED_FILES_SHOWN = 200


def environment() -> Environment:
    return Environment(loader=FileSystemLoader(TEMPLATES), autoescape=True, undefined=StrictUndefined,
                       trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True)


def generation_time() -> str:
    return datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")   # noqa: UP017 (py3.10)


def build_report(root: Path, params: Params, params_file: Path, report: str = REPORT,
                 generated_at: str | None = None) -> str:
    """The HTML text of the report of the pipeline's outputs under `root`. `generated_at` is the one
    date in the page (now, by default): with it fixed, equal inputs give equal bytes."""
    root = Path(root)
    inputs = load_inputs(root, params, Path(params_file))
    report_dir = (root / report).parent
    skipped = inputs.terrain_stats["skipped"]
    curves = experiment_curve_figures(inputs)
    return environment().get_template(TEMPLATE).render(
        provenance=provenance(root, params, inputs.params_sha256),
        generated_at=generated_at or generation_time(),
        rerun=RERUN,
        tables={**all_tables(inputs, report_dir), **performance_tables(inputs), "reference": reference_table(inputs),
                "convergence-targets": convergence_table(inputs)},
        experiment_tables=[study_settings_table(inputs),
                           *all_experiment_tables(inputs, {key.removeprefix("experiment-") for key in curves})],
        experiment_figures=curves,
        lineage=load_lineage(root),
        figures={**all_figures(inputs), **init_figures(inputs)},
        inputs=inputs.files,
        skipped_by_reason=sorted((skipped.get("by_reason") or {}).items()),
        skipped_files=skipped["files"][:SKIPPED_FILES_SHOWN],
        skipped_total=len(skipped["files"]),
        segmentation_sample_names=[str(name) for name in inputs.segmentation_samples["names"]],
        roughness_sample_names=[str(name) for name in inputs.roughness_samples["names"]],
        absent_classes=inputs.segmentation["absent_classes"],
        selected=inputs.roughness["selected"],
        device=inputs.timing["device"],
    )
