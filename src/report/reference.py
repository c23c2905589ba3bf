"""This run against the committed one.

reports/reference.json (RunReference in src/core/outputs.py) is a snapshot of the run whose results are
committed in the repository: the tree digest of each data stage's output folder (data/raw,
data/terrain, data/roughness), the headline metrics (both networks' val mean IoU and class-average
accuracy, every roughness branch's RMSE and RMSLE and the mean baseline's RMSE, the drive's counts),
the CPU it was made on and where it came from (git commit, params.yaml's hash, profile, versions;
nothing of dvc.lock). It is written by hand, after a `dvc repro` whose results are committed:

    python -m src.report.reference            # writes reports/reference.json (atomically)
    python -m src.report.reference --check    # exit 1 unless it holds this workspace's run

The report's section "This run against the committed one" (`reference_table`) has one row per
headline value: this run's, the committed one, the difference and a verdict. The data stages write
byte-identical files on any x86 CPU, so a data folder is "identical" or "differs". A training on
another CPU may differ in the last bits (oneDNN picks its kernels by ISA), so a metric is
"identical", "within the seed spread" when |this − committed| <= SPREAD_FACTOR x the standard
deviation over the seeds of the same setting in an experiment's summary, "outside the seed spread"
when larger, and "differs; no seed spread measured" where no experiment measures one."""

from __future__ import annotations

import contextlib
import hashlib
import os
import platform
import sys
from dataclasses import dataclass
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

from src.core import outputs
from src.core.config import PARAMS_FILE, Params, load_params
from src.core.errors import ArgumentParser, DataError, add_debug_flag, one_line_errors
from src.report import hand_run_files
from src.report.cells import Cell, Table, at, label, ours
from src.report.experiments import experiment_sweeps, matching_row, number
from src.report.formatting import NOT_COMPARABLE, format_number
from src.report.inputs import (
    DATA_FOLDERS,
    REFERENCE,
    ROUGHNESS_METRICS,
    SEGMENTATION_METRICS,
    TRAVERSE_METRICS,
    ReportInputs,
    default_course,
    ordered,
    tree_digest,
)
from src.report.provenance import git_state
from src.robot import records as traverse_files

TITLE = "The data folders and headline metrics, this run beside the committed one"
SPREAD_FACTOR = 2.0            # within the seed spread: |this − committed| <= 2 x the std over the seeds
COMMAND = "python -m src.report.reference"
SEGMENTATION_KEYS = (("mean_iou", "val mean IoU"), ("class_average_accuracy", "val class-average accuracy"))
ROUGHNESS_KEYS = (("rmse", "val RMSE (cm)"), ("rmsle", "val RMSLE"))
TRAVERSE_KEYS = (("frames", "frames of the drive", 0), ("wrong_state_frames", "wrong-state frames", 0),
                 ("wrong_state.stretched_on_rough", "… stretched on rough/deformable ground", 0),
                 ("wrong_state.stretched_in_hold", "… stretched inside the hold", 0),
                 ("wrong_state.bent_on_flat", "… bent on flat ground", 0), ("toggles", "state toggles", 0),
                 ("expected_toggles", "state toggles of the reference policy", 0),
                 ("missed_switches", "terrain changes without a switch", 0),
                 ("terrain_accuracy", "share of frames whose terrain the model saw right", 4))
# where the std over the seeds of a headline metric is measured: experiment, its metric
SPREADS = {"segmentation": ("networks", "val_{key}"), "roughness": ("roughness_grid", "val_{key}")}
ISA_LEVELS = (("amx_tile", "AMX"), ("avx512f", "AVX-512"), ("avx2", "AVX2"), ("avx", "AVX"), ("sse4_2", "SSE4.2"))
VECTOR_FLAGS = ("sse4_2", "avx", "avx2", "fma", "f16c", "avx_vnni", "avx512f", "avx512bw", "avx512vl", "avx512_vnni",
                "avx512_bf16", "avx512_fp16", "amx_tile", "amx_int8", "amx_bf16")
VERSIONS = ("torch", "numpy")

IDENTICAL = "identical"
DIFFERS = "differs"
WITHIN = "within the seed spread"
OUTSIDE = "outside the seed spread"
NO_SPREAD = "differs; no seed spread measured"
NOT_COMMITTED = "not in the committed run"
NOT_HERE = "not in this run"
VERDICT_KINDS = {IDENTICAL: "identical", WITHIN: "within", OUTSIDE: "outside", DIFFERS: "outside",
                 NO_SPREAD: "differs", NOT_COMMITTED: "missing", NOT_HERE: "missing"}


# ------------------------------------------------------------------------------- the snapshot

def cpu_info(cpuinfo: str | None = None) -> dict:
    """This machine's CPU (ReferenceMachine): model and cores, its widest vector ISA and the vector flags
    /proc/cpuinfo lists (`cpuinfo`: that file's text, read when None)."""
    if cpuinfo is None:
        cpuinfo = ""
        with contextlib.suppress(OSError):
            cpuinfo = Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace")
    model, flags = "", set()
    for line in cpuinfo.splitlines():
        name, _, value = line.partition(":")
        name = name.strip().lower()
        if name == "model name" and not model:
            model = value.strip()
        elif name in ("flags", "features") and not flags:
            flags = set(value.split())
    model = model or platform.processor() or platform.machine() or "unknown"
    isa = next((title for flag, title in ISA_LEVELS if flag in flags), platform.machine() or "unknown")
    return {"cpu": f"{model} ({os.cpu_count()} cores)", "isa": isa,
            "vector_flags": [flag for flag in VECTOR_FLAGS if flag in flags], "machine": platform.machine()}


def versions() -> dict[str, str]:
    """python and the packages that decide a training's bits, without importing them."""
    found = {"python": platform.python_version()}
    for package in VERSIONS:
        try:
            found[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            found[package] = "not installed"
    return found


def source(root: Path, params: Params, params_file: Path) -> dict:
    """Where the run came from (ReferenceSource): the commit, params.yaml, the versions; not dvc.lock."""
    commit, dirty = git_state(root)
    return {"commit": commit, "dirty": dirty, "params_sha256": hashlib.sha256(params_file.read_bytes()).hexdigest(),
            "profile": params.profile, "data_source": str(params.data.source), "seed": int(params.seed),
            "versions": versions(),
            "written_at": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")}   # noqa: UP017 (py3.10)


def headline(segmentation: dict, roughness: dict, traverse: dict) -> dict:
    """The headline values of one run's metrics files: RunReference's segmentation, roughness, traverse
    (the default drive's)."""
    drive = traverse["courses"][default_course(traverse)]
    return {"segmentation": {network: {key: scores["without_threshold"][key] for key, _ in SEGMENTATION_KEYS}
                             for network, scores in segmentation["models"].items()},
            "roughness": {"models": {name: {key: scores[key] for key, _ in ROUGHNESS_KEYS}
                                     for name, scores in roughness["models"].items()},
                          "baseline_rmse": roughness["baseline"]["rmse"]},
            "traverse": {key: drive[key] for key in hand_run_files.ReferenceTraverse.__annotations__}}


def data_digests(root: Path) -> dict[str, str]:
    """Each data folder's tree digest; a folder not there is a DataError (nothing to snapshot)."""
    found = {}
    for folder in DATA_FOLDERS:
        digest = tree_digest(root / folder)
        if digest is None:
            raise outputs.missing_file(folder)
        found[folder] = digest
    return found


def snapshot(root: Path, params: Params, params_file: Path) -> dict:
    """RunReference of the run in the workspace at `root` (its data folders and metrics files)."""
    root = Path(root)
    metrics = headline(read(root, SEGMENTATION_METRICS, outputs.SegmentationMetrics),
                       read(root, ROUGHNESS_METRICS, outputs.RoughnessMetrics),
                       read(root, TRAVERSE_METRICS, traverse_files.TraverseMetrics))
    payload = {"machine": cpu_info(), "source": source(root, params, Path(params_file)), "data": data_digests(root),
               **metrics}
    outputs.check(hand_run_files.RunReference, payload, REFERENCE)
    return payload


def read(root: Path, relative: str, schema: object) -> dict:
    return outputs.read_output(root, relative, schema)


def compared_part(reference: dict) -> dict:
    """What `--check` compares: the data and the metrics, not the machine or the source."""
    return {key: reference[key] for key in ("data", "segmentation", "roughness", "traverse")}


def differences(old: object, new: object, prefix: str = "") -> list[str]:
    """The dotted keys at which two snapshots' values differ."""
    if isinstance(old, dict) and isinstance(new, dict):
        return [found for key in sorted(set(old) | set(new))
                for found in differences(old.get(key), new.get(key), f"{prefix}{key}.")]
    return [] if old == new else [prefix.rstrip(".")]


def main(argv: list[str] | None = None) -> None:
    parser = ArgumentParser(prog=COMMAND, description="Write reports/reference.json, the snapshot of the committed "
                            "run the report compares this run with, from the workspace's outputs (after a "
                            "`dvc repro` whose results are committed).")
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 unless the file holds this workspace's data and metrics")
    parser.add_argument("--root", type=Path, default=Path("."), help="the workspace (default: the current folder)")
    parser.add_argument("--output", type=Path, default=None, help=f"where to write (default: <root>/{REFERENCE})")
    add_debug_flag(parser)
    arguments = parser.parse_args(argv)
    with one_line_errors("reference"):
        root = arguments.root
        output = arguments.output or root / REFERENCE
        params_file = root / PARAMS_FILE
        now = snapshot(root, load_params(params_file), params_file)
        if arguments.check:
            if not output.is_file():
                raise DataError(output, f"missing: `{COMMAND}` writes it")
            committed = outputs.read_output(output.parent, output.name, hand_run_files.RunReference)
            changed = differences(compared_part(committed), compared_part(now))
            if changed:
                shown = ", ".join(changed[:5]) + (f" and {len(changed) - 5} more" if len(changed) > 5 else "")
                print(f"reference: {output} differs from this workspace at {shown}", file=sys.stderr)
                raise SystemExit(1)
            print(f"reference: {output} holds this workspace's data and metrics")
            return
        outputs.write_output(output, hand_run_files.RunReference, now)
        print(f"reference: wrote {output} ({now['machine']['cpu']}, {now['machine']['isa']}; commit "
              f"{now['source']['commit'][:12]}{', dirty tree' if now['source']['dirty'] else ''})")


# -------------------------------------------------------------------------- the report's section

def verdict(this: float | None, committed: float | None, spread: float | None) -> str:
    """A metric's verdict: identical (equal to the last bit, or both undefined), else within or outside
    SPREAD_FACTOR x `spread` (the std over the seeds), or no spread measured (None)."""
    if this == committed:
        return IDENTICAL
    if this is None or committed is None:
        return DIFFERS
    if spread is None:
        return NO_SPREAD
    return WITHIN if abs(this - committed) <= SPREAD_FACTOR * spread else OUTSIDE


def digest_verdict(this: str | None, committed: str | None) -> str:
    if this is None:
        return NOT_HERE
    if committed is None:
        return NOT_COMMITTED
    return IDENTICAL if this == committed else DIFFERS


def verdict_cell(text: str, note: str = "") -> Cell:
    return Cell(text, f"verdict {VERDICT_KINDS[text]}", note=note)


@dataclass(frozen=True)
class Spread:
    """The std over the seeds of one setting in an experiment's summary."""

    std: float | None
    experiment: str
    seeds: int
    sizes: str


def seed_spread(inputs: ReportInputs, experiment: str, setting: dict[str, str], metric: str) -> Spread | None:
    """The std of `metric` over the seeds of `setting` in `experiment`; None where it measured none
    (not run, not that setting, one seed)."""
    sweep = experiment_sweeps(inputs).get(experiment)
    row = None if sweep is None else matching_row(sweep, setting)
    if row is None or f"{metric}_std" not in row or number(row[f"{metric}_std"]) is None:
        return None
    return Spread(number(row[f"{metric}_std"]), experiment, int(row["seeds"]),
                  " ".join(sweep.info.get("sizes") or []) or "the profile's sizes")


def small(value: float, signed: bool = False) -> str:
    """A difference or a spread: 4 decimals, or 2 significant digits where that would show 0."""
    if value != 0 and abs(value) < 5e-5:
        return format_number(value, 1, signed=signed, scientific=True)
    return format_number(value, 4, signed=signed)


def difference_cell(this: float | None, committed: float | None, digits: int) -> Cell:
    if this is None or committed is None:
        return Cell(NOT_COMPARABLE, "difference")
    value = this - committed
    if value == 0:
        return Cell("0", "difference", value=0.0, note="this run − the committed one")
    text = format_number(value, 0, signed=True) if digits == 0 else small(value, signed=True)
    return Cell(text, "difference", value=value, note="this run − the committed one")


def spread_cell(spread: Spread | None) -> Cell:
    if spread is None:
        return Cell("no seed spread measured", "derived")
    return Cell(f"{small(spread.std)} (experiment {spread.experiment}, {spread.seeds} seeds, reduced size)", "derived",
                value=spread.std, note=f"std over {spread.seeds} seeds of experiment {spread.experiment}'s "
                                       f"reduced-size trainings ({spread.sizes}); within the seed spread: "
                                       f"|this − committed| ≤ {SPREAD_FACTOR:g} × std")


def committed_cell(reference: dict, dotted: str, digits: int) -> tuple[bool, Cell]:
    """(whether the committed run holds `dotted`, its cell)."""
    try:
        value = at(reference, dotted)
    except (KeyError, IndexError, TypeError):
        return False, Cell(NOT_COMPARABLE, "committed", note=NOT_COMMITTED)
    value = None if value is None else float(value)
    return True, Cell(format_number(value, digits), "committed", f"{REFERENCE}#{dotted}", value, digits)


def metric_row(title: str, this: Cell | None, reference: dict, dotted: str, digits: int,
               spread: Spread | None) -> list[Cell]:
    """this run's value (None: not in this run), the committed one, their difference, the spread, the verdict."""
    held, committed = committed_cell(reference, dotted, digits)
    if this is None:
        found = NOT_HERE
    elif not held:
        found = NOT_COMMITTED
    else:
        found = verdict(this.value, committed.value, None if spread is None else spread.std)
    this = this or Cell(NOT_COMPARABLE, "ours", note=NOT_HERE)
    return [label(title), this, committed, difference_cell(this.value, committed.value, digits), spread_cell(spread),
            verdict_cell(found)]


def digest_row(folder: str, this: str | None, committed: str | None) -> list[Cell]:
    def shown(digest: str | None, role: str) -> Cell:
        return Cell(digest[:16] + "…", role, note=f"sha256 {digest}") if digest else Cell("missing", role)

    return [label(f"{folder}/ (tree digest)"), shown(this, "hash"), shown(committed, "hash committed"),
            Cell(NOT_COMPARABLE, "difference"), Cell("the same bytes expected on any x86 CPU", "derived"),
            verdict_cell(digest_verdict(this, committed))]


def reference_rows(inputs: ReportInputs, reference: dict) -> list[list[Cell]]:
    rows = [digest_row(folder, inputs.data_digests.get(folder), reference["data"].get(folder))
            for folder in ordered(set(DATA_FOLDERS) | set(reference["data"]), DATA_FOLDERS)]
    segmentation, roughness, traverse = inputs.segmentation, inputs.roughness, inputs.traverse
    experiment, metric = SPREADS["segmentation"]
    for network in ordered(set(inputs.networks) | set(reference["segmentation"]), inputs.networks):
        for key, title in SEGMENTATION_KEYS:
            this = (ours(segmentation, SEGMENTATION_METRICS, f"models.{network}.without_threshold.{key}")
                    if network in segmentation["models"] else None)
            rows.append(metric_row(f"{network}: {title}", this, reference, f"segmentation.{network}.{key}", 4,
                                   seed_spread(inputs, experiment, {"model": network}, metric.format(key=key))))
    experiment, metric = SPREADS["roughness"]
    for name in ordered(set(inputs.roughness_models) | set(reference["roughness"]["models"]), inputs.roughness_models):
        setting = dict(zip(("optimizer", "loss"), name.split("-", 1), strict=False))
        for key, title in ROUGHNESS_KEYS:
            this = ours(roughness, ROUGHNESS_METRICS, f"models.{name}.{key}") if name in roughness["models"] else None
            rows.append(metric_row(f"{name}: {title}", this, reference, f"roughness.models.{name}.{key}", 4,
                                   seed_spread(inputs, experiment, setting, metric.format(key=key))))
    rows.append(metric_row("mean baseline: val RMSE (cm)", ours(roughness, ROUGHNESS_METRICS, "baseline.rmse"),
                           reference, "roughness.baseline_rmse", 4, None))
    drive = f"courses.{default_course(traverse)}"
    for key, title, digits in TRAVERSE_KEYS:
        rows.append(metric_row(f"default drive: {title}", ours(traverse, TRAVERSE_METRICS, f"{drive}.{key}", digits),
                               reference, f"traverse.{key}", digits, None))
    return rows


def machine_note(inputs: ReportInputs, reference: dict) -> list[str]:
    """Where the committed run was made and where this one is, and what their difference means."""
    machine, made = reference["machine"], reference["source"]
    here = cpu_info()
    tree = {None: "outside git", True: "with uncommitted changes", False: "clean tree"}[made["dirty"]]
    versions_made = ", ".join(f"{name} {version}" for name, version in sorted(made["versions"].items()))
    notes = [f"The committed run ({REFERENCE}, written {made['written_at']}): made on {machine['cpu']}, "
             f"{machine['isa']}, at commit {made['commit'][:12]} ({tree}), profile {made['profile']}, data "
             f"{made['data_source']}, seed {made['seed']}, params.yaml sha256 {made['params_sha256'][:16]}…, "
             f"{versions_made}. This machine: {here['cpu']}, {here['isa']}, "
             + ", ".join(f"{name} {version}" for name, version in sorted(versions().items())) + "."]
    if here["isa"] == machine["isa"]:
        notes.append(f"The same ISA ({here['isa']}) as the committed run's: with the same code and params.yaml, "
                     "every row should be identical.")
    else:
        notes.append(f"Another ISA than the committed run's ({here['isa']} here, {machine['isa']} there): the data "
                     "folders should still be identical, but the trainings may differ in the last bits (oneDNN "
                     "picks its kernels by ISA), and every metric after them with them.")
    if made["params_sha256"] != inputs.params_sha256:
        notes.append(f"params.yaml differs from the committed run's (sha256 {inputs.params_sha256[:16]}… here): the "
                     "rows compare different settings, so differences are expected.")
    return notes


def rule_note(inputs: ReportInputs) -> str:
    spreads = []
    for training, (experiment, _) in SPREADS.items():
        sweep = experiment_sweeps(inputs).get(experiment)
        sizes = " ".join(sweep.info.get("sizes") or []) if sweep is not None else ""
        spreads.append(f"{training} from experiment {experiment}"
                       + (f" ({sizes})" if sizes else "" if sweep is not None else " (not run)"))
    return ("Verdicts: a data folder is identical when its tree digest (sha256 over every file's relative path and "
            "bytes) is the committed one. A metric is identical when it equals the committed value to the last bit; "
            f"otherwise it is within the seed spread when |this − committed| ≤ {SPREAD_FACTOR:g} × the standard "
            "deviation over the seeds of the same setting, outside it when larger, and \"no seed spread measured\" "
            f"where no experiment measures one (the mean baseline, which depends on the data only, and the drive). "
            f"The spreads come from the experiments' reduced-size trainings, not from the full-size trainings "
            f"compared here: {'; '.join(spreads)}. They are a yardstick for a last-bits difference, not these "
            "runs' own spread.")


def reference_table(inputs: ReportInputs) -> Table:
    """The section "This run against the committed one": a row per headline value, or one sentence
    saying that no run is committed yet and how to make the file."""
    reference = inputs.reference
    source = f"{REFERENCE} ({COMMAND}, committed) beside this run's data folders and metrics/*.json"
    columns = ("what", "this run", "committed", "this − committed", "seed spread (std)", "verdict")
    if reference is None:
        return Table("reference", TITLE, "", source, columns, [],
                     [f"No committed run to compare with: {REFERENCE} is missing (`{COMMAND}` writes it from the "
                      "outputs of a finished `dvc repro`)."])
    rows = reference_rows(inputs, reference)
    counts: dict[str, int] = {}
    for row in rows:
        counts[row[-1].text] = counts.get(row[-1].text, 0) + 1
    summary = "; ".join(f"{count} {text}" for text, count in sorted(counts.items(), key=lambda item: -item[1]))
    return Table("reference", TITLE, "", source, columns, rows,
                 [f"{len(rows)} headline values: {summary}.", *machine_note(inputs, reference), rule_note(inputs)])


if __name__ == "__main__":
    main()
