"""The roughness dataset (Sec. IV-A.2, App. D.2): GeoMat patches at the 400 and 800 scales,
resized to 100x100, with per-pixel ground-truth roughness in cm and a validity mask."""

from __future__ import annotations

import os
from collections import Counter
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path

import cv2
import numpy as np

from src.core.config.data import RoughnessSettings
from src.core.errors import DataError
from src.core.progress import progress
from src.data.geomat import CLASSES, list_patches, patch_scale, read_patch, split_folder_index
from src.data.parallel import ordered_map
from src.data.patch_camera import check_footprint, footprint_cm, patch_intrinsics
from src.data.roughness import roughness_map
from src.data.value_summary import ValueSummary


@dataclass(frozen=True)
class PatchGeometry:
    """What a patch's file said about its geometry (stats.json's `cameras` and `footprint_cm`)."""

    class_name: str
    camera: str                 # "patch" | "photo": the camera its Intrinsics described
    footprint_cm: float         # the back-projected patch's extent on the ground
    scale: int | None           # the crop's size in photo pixels (its file name's)


@dataclass(frozen=True)
class GroundTruth:
    """One patch's training sample (`arrays`: image uint8 HxWx3, roughness float32 cm, 0 where
    invalid, valid bool, class_index) and what its file said about it."""

    arrays: dict[str, np.ndarray]
    camera: str
    footprint_cm: float
    scale: int | None

    @property
    def geometry(self) -> PatchGeometry:
        class_name = CLASSES[int(self.arrays["class_index"]) - 1]
        return PatchGeometry(class_name, self.camera, self.footprint_cm, self.scale)


def ground_truth(path: Path, settings: RoughnessSettings) -> GroundTruth:
    """One patch -> its roughness ground truth (App. D.2), back-projected with the patch's own camera."""
    patch = read_patch(path, settings.depth_sign, settings.crop_field)
    scale = patch_scale(path)
    depth, image = patch.depth, patch.image
    intrinsics, camera = patch_intrinsics(path, patch.intrinsics, patch.crop, depth.shape, scale, settings)
    footprint = footprint_cm(depth, intrinsics, settings.depth_to_cm)
    check_footprint(path, footprint, scale, settings)
    size = settings.patch_size
    if depth.shape != (size, size):   # resize the crop, scaling the intrinsics with it
        intrinsics = intrinsics.copy()
        intrinsics[0] *= size / depth.shape[1]
        intrinsics[1] *= size / depth.shape[0]
        depth = cv2.resize(depth, (size, size), interpolation=cv2.INTER_NEAREST)
        image = cv2.resize(image, (size, size), interpolation=cv2.INTER_AREA)
    try:
        roughness = roughness_map(depth, intrinsics, k=settings.neighbours) * settings.depth_to_cm
    except ValueError as error:
        raise DataError(path, str(error)) from error
    valid = np.isfinite(roughness)
    arrays = {"image": image, "roughness": np.where(valid, roughness, 0.0).astype(np.float32),
              "valid": valid, "class_index": np.int64(patch.class_index)}
    return GroundTruth(arrays, camera, footprint, scale)


def output_name(relative: Path, split_folders: dict[str, str]) -> str:
    """A patch's output file name: its path below the root without the split folder, `_`-joined,
    spaces dropped (train/Asphalt/Asphalt_014_400x400_005.mat -> Asphalt_Asphalt_014_400x400_005)."""
    parts = list(relative.with_suffix("").parts)
    index = split_folder_index(tuple(parts[:-1]), split_folders)
    if index is not None:
        del parts[index]
    return "_".join(parts).replace(" ", "")


@dataclass(frozen=True)
class BuiltPatch:
    """A patch written by build_patch: its valid roughness values and its geometry."""

    values: np.ndarray
    geometry: PatchGeometry


def build_patch(settings: RoughnessSettings, job: tuple[Path, Path]) -> BuiltPatch:
    """One patch's ground truth, written to `job`'s part file (a worker process may run this)."""
    path, part = job
    truth = ground_truth(path, settings)
    np.savez_compressed(part, **truth.arrays)
    return BuiltPatch(truth.arrays["roughness"][truth.arrays["valid"]], truth.geometry)


def build_roughness_dataset(geomat_root: str, roughness: RoughnessSettings, out_dir: Path, workers: int = 1
                            ) -> dict:
    """Write `out_dir/{train,val}/<patch>.npz` and return the statistics. The patches are built on
    `workers` processes, with the same bytes for any number; memory holds one patch at a time."""
    folders = asdict(roughness.split_folders)
    files, left_out = list_patches(geomat_root, roughness.scales, folders)
    root = Path(geomat_root)
    edges = np.linspace(0.0, roughness.histogram_max_cm, roughness.histogram_bins + 1)
    skipped: list[dict] = []
    geometry: list[PatchGeometry] = []
    summary = {}
    for split, paths in files.items():
        (out_dir / split).mkdir(parents=True, exist_ok=True)
        targets = [out_dir / split / f"{output_name(path.relative_to(root), folders)}.npz" for path in paths]
        jobs = [(path, target.with_name(f".part-{index}.npz")) for index, (path, target) in
                enumerate(zip(paths, targets, strict=True))]
        values = ValueSummary(edges)
        classes: Counter = Counter()
        written: list[Path] = []
        outcomes = progress(ordered_map(partial(build_patch, roughness), jobs, workers),
                            f"build_roughness {split}", len(jobs))
        for (path, part), target, outcome in zip(jobs, targets, outcomes, strict=True):
            if target.exists():      # two patches of one name (in every mode: not a bad file)
                skipped.append({"file": str(path), "reason": "output name taken",
                                "detail": f"another patch already gave the output name {target.name}"})
            elif isinstance(outcome, DataError):
                if roughness.on_bad_file == "error":
                    raise outcome
                skipped.append({"file": outcome.path, "reason": outcome.reason, "detail": outcome.problem})
            else:
                os.replace(part, target)
                written.append(target)
                values.add(outcome.values)
                classes[outcome.geometry.class_name] += 1
                geometry.append(outcome.geometry)
            part.unlink(missing_ok=True)
        if not written:
            raise DataError(root, f"no usable patches in {split} ({len(skipped)} skipped)")
        if not values.count:
            raise DataError(root, f"no valid roughness pixel in any {split} patch")
        summary[split] = {"patches": len(written),
                          **values.summary(lambda written=written: map(valid_roughness, written)),
                          "patches_by_class": dict(sorted(classes.items()))}
    return {"splits": summary, "scales": roughness.scales, "neighbours": roughness.neighbours,
            "patch_size": roughness.patch_size, "unit": "cm",
            **geometry_stats(geometry),
            "left_out": left_out,
            "skipped": {"total": len(skipped), "files": skipped,
                        "by_reason": dict(sorted(Counter(item["reason"] for item in skipped).items()))}}


def valid_roughness(path: Path) -> np.ndarray:
    """A written patch's valid roughness values (the second pass of its split's percentiles)."""
    with np.load(path) as sample:
        return sample["roughness"][sample["valid"]]


def geometry_stats(geometry: list[PatchGeometry]) -> dict:
    """What the built patches' files said about their geometry: the cameras their Intrinsics
    described, and their footprints (none when nothing was built)."""
    return {"cameras": dict(sorted(Counter(patch.camera for patch in geometry).items())),
            "footprint_cm": footprints(geometry) if geometry else {}}


def footprints(geometry: list[PatchGeometry]) -> dict:
    """The patches' ground footprints (cm) per crop scale and per class: a wrong depth unit or
    camera shows as footprints that do not grow with the scale, or mm per photo pixel far from
    a close-range photo's."""
    def spread(values: list[float]) -> dict:
        values = np.asarray(values, np.float64)
        return {"patches": int(values.size), "min": float(values.min()), "median": float(np.median(values)),
                "max": float(values.max())}

    by_scale: dict[str, list[float]] = {}
    by_class: dict[str, list[float]] = {}
    for patch in geometry:   # every built patch has a scale (list_patches)
        if not np.isfinite(patch.footprint_cm):
            continue
        by_scale.setdefault(str(patch.scale), []).append(patch.footprint_cm)
        by_class.setdefault(patch.class_name, []).append(patch.footprint_cm)
    scales = {scale: {**spread(values), "mm_per_photo_pixel": float(np.median(values)) * 10.0 / int(scale)}
              for scale, values in by_scale.items()}
    return {"by_scale": dict(sorted(scales.items(), key=lambda item: int(item[0]))),
            "by_class": {name: spread(values) for name, values in sorted(by_class.items())}}
