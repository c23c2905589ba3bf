"""Check a dataset root before a long job: `python -m src.data.check ade20k|opensurfaces|geomat ROOT`.

Reads the root with the loaders the stages use (and params.yaml's mapping and roughness settings)
and prints what they would make of it: usable items, every skip by reason with examples, the class
histogram and, for GeoMat, which camera the patches' Intrinsics describe and their footprint per
crop scale (src/data/patch_camera.py). Nothing is written but `--json OUT`. Exit status 1 when
nothing is usable."""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from src.core.atomic import write_json
from src.core.config import load_params
from src.core.config.data import ADE20K_LAYOUTS, RoughnessSettings, TerrainSettings
from src.core.errors import ArgumentParser, DataError, add_debug_flag, one_line_errors
from src.core.paths import PARAMS
from src.core.progress import progress
from src.core.terrain_classes import TERRAIN_LABELS
from src.data.build_roughness import geometry_stats, ground_truth
from src.data.build_terrain import Source, ade20k_source, opensurfaces_source, read_sample, too_little_terrain
from src.data.geomat import list_patches

DATASETS = ("ade20k", "opensurfaces", "geomat")
EXAMPLES = 3                 # files shown per skip reason


@dataclass
class Findings:
    """What a check found: usable items, skips by reason (with the first few files), a histogram."""

    dataset: str
    root: str
    usable: int = 0
    skipped: Counter = field(default_factory=Counter)
    examples: dict[str, list[str]] = field(default_factory=dict)
    classes: Counter = field(default_factory=Counter)
    extra: dict = field(default_factory=dict)

    def skip(self, error: DataError, reason: str | None = None) -> None:
        reason = reason or error.reason
        self.skipped[reason] += 1
        if len(self.examples.setdefault(reason, [])) < EXAMPLES:
            self.examples[reason].append(f"{error.path}: {error.problem}")

    def as_json(self) -> dict:
        return {"dataset": self.dataset, "root": self.root, "usable": self.usable,
                "skipped": dict(sorted(self.skipped.items())), "examples": self.examples,
                "classes": dict(sorted(self.classes.items())), **self.extra}


def check_images(source: Source, settings: TerrainSettings, findings: Findings) -> None:
    """Each photo and its labels read as build_terrain reads them (before its selection); the
    histogram counts pixels per label at the photo's own size."""
    for problem in source.problems:
        findings.skip(problem, "unpaired file")
    for sample in progress(source.samples, f"check {source.name}", len(source.samples)):
        try:
            _, labels = read_sample(source, sample, settings)
        except DataError as error:
            findings.skip(error)
            continue
        shortfall = too_little_terrain(labels, settings)
        if shortfall:
            findings.skip(DataError(sample.image_path, shortfall), "too little terrain")
            continue
        findings.usable += 1
        counts = np.bincount(labels.ravel(), minlength=len(TERRAIN_LABELS))
        findings.classes.update({name: int(count) for name, count in zip(TERRAIN_LABELS, counts, strict=True)})


def check_patches(root: str, settings: RoughnessSettings, findings: Findings) -> None:
    """Each patch through the roughness ground truth, as build_roughness makes it."""
    files, left_out = list_patches(root, settings.scales, asdict(settings.split_folders))
    built = []
    for split, paths in files.items():
        for path in progress(paths, f"check geomat {split}", len(paths)):
            try:
                truth = ground_truth(path, settings)
            except DataError as error:
                findings.skip(error)
                continue
            findings.usable += 1
            findings.classes[truth.geometry.class_name] += 1
            built.append(truth.geometry)
    findings.extra = {"patches_by_split": {split: len(paths) for split, paths in files.items()},
                      "left_out": left_out, **geometry_stats(built)}


def check(dataset: str, root: str, layout: str | None = None, params_file: str | Path = PARAMS) -> Findings:
    """Read `root` as `dataset` with the loaders and settings the stages use."""
    params = load_params(params_file)
    findings = Findings(dataset, str(root))
    if dataset == "geomat":
        check_patches(root, params.roughness, findings)
        return findings
    terrain = params.terrain
    if dataset == "ade20k":
        source = ade20k_source(root, layout or params.data.ade20k_layout, terrain)
    else:
        source = opensurfaces_source(root, terrain)
    check_images(source, terrain, findings)
    return findings


def report(findings: Findings) -> str:
    """The findings as a few readable lines."""
    lines = [f"{findings.dataset} at {findings.root}: {findings.usable} usable, "
             f"{sum(findings.skipped.values())} skipped"]
    for reason, count in sorted(findings.skipped.items()):
        lines.append(f"  skipped, {reason}: {count}")
        lines += [f"    e.g. {example}" for example in findings.examples[reason]]
    total = sum(findings.classes.values()) or 1
    unit = "patches" if findings.dataset == "geomat" else "pixels"
    lines.append(f"  classes ({unit}): " + ", ".join(f"{name} {count} ({count / total:.1%})"
                                                      for name, count in sorted(findings.classes.items())))
    if findings.dataset == "geomat":
        lines.append(f"  left out on purpose: {findings.extra['left_out'] or 'none'}")
        lines.append(f"  cameras: {findings.extra['cameras']}")
        for scale, spread in findings.extra["footprint_cm"].get("by_scale", {}).items():
            lines.append(f"  footprint at scale {scale}: median {spread['median']:.1f} cm ({spread['min']:.1f}-"
                         f"{spread['max']:.1f}), {spread['mm_per_photo_pixel']:.2f} mm per photo pixel")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = ArgumentParser(prog="python -m src.data.check", description=__doc__.splitlines()[0])
    parser.add_argument("dataset", choices=DATASETS)
    parser.add_argument("root", help="the dataset's root folder (as data.<dataset>_root)")
    parser.add_argument("--layout", choices=ADE20K_LAYOUTS,
                        help="ADE20K only; default: params.yaml's data.ade20k_layout")
    parser.add_argument("--params", default=str(PARAMS), help="the settings file (default: %(default)s)")
    parser.add_argument("--json", type=Path, help="also write the findings here as JSON")
    add_debug_flag(parser)
    args = parser.parse_args(argv)
    with one_line_errors("check"):
        findings = check(args.dataset, args.root, args.layout, args.params)
        print(report(findings))
        if args.json:
            write_json(args.json, findings.as_json())
    if findings.usable == 0:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
