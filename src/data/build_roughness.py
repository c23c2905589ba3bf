"""The roughness dataset (Sec. IV-A.2, App. D.2): GeoMat patches at the 400 and 800 scales,
resized to 100x100, with per-pixel ground-truth roughness in cm and a validity mask."""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from src.core.config.data import RoughnessSettings
from src.core.errors import DataError
from src.data.geomat import CLASSES, list_patches, patch_scale, read_patch, split_folder_index
from src.data.patch_camera import check_footprint, footprint_cm, patch_intrinsics
from src.data.roughness import roughness_map


@dataclass(frozen=True)
class GroundTruth:
    """One patch's training sample (`arrays`: image uint8 HxWx3, roughness float32 cm, 0 where
    invalid, valid bool, class_index) and what its file said about it."""

    arrays: dict[str, np.ndarray]
    camera: str                 # "patch" | "photo": the camera its Intrinsics described
    footprint_cm: float         # the back-projected patch's extent on the ground
    scale: int | None           # the crop's size in photo pixels (its file name's)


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


def build_roughness_dataset(geomat_root: str, roughness: RoughnessSettings, out_dir: Path) -> dict:
    """Write `out_dir/{train,val}/<patch>.npz` and return the statistics."""
    folders = asdict(roughness.split_folders)
    files, left_out = list_patches(geomat_root, roughness.scales, folders)
    skipped: list[dict] = []
    values: dict[str, list[np.ndarray]] = {"train": [], "val": []}
    classes: dict[str, Counter] = {"train": Counter(), "val": Counter()}
    geometry: list[tuple[str, GroundTruth]] = []
    root = Path(geomat_root)
    for split, paths in files.items():
        for path in tqdm(paths, desc=f"build_roughness {split}", leave=False, disable=None):
            target = out_dir / split / f"{output_name(path.relative_to(root), folders)}.npz"
            if target.exists():           # two patches of one name (in every mode: not a bad file)
                skipped.append({"file": str(path), "reason": "output name taken",
                                "detail": f"another patch already gave the output name {target.name}"})
                continue
            try:
                truth = ground_truth(path, roughness)
            except DataError as error:
                if roughness.on_bad_file == "error":
                    raise
                skipped.append({"file": error.path, "reason": error.reason, "detail": error.problem})
                continue
            sample = truth.arrays
            target.parent.mkdir(parents=True, exist_ok=True)
            np.savez_compressed(target, **sample)
            values[split].append(sample["roughness"][sample["valid"]])
            class_name = CLASSES[int(sample["class_index"]) - 1]
            classes[split][class_name] += 1
            geometry.append((class_name, truth))
    if not values["train"] or not values["val"]:
        raise DataError(root, f"no usable patches in train or val ({len(skipped)} skipped)")
    edges = np.linspace(0.0, roughness.histogram_max_cm, roughness.histogram_bins + 1)
    summary = {}
    for split, chunks in values.items():
        all_values = np.concatenate(chunks)
        histogram, _ = np.histogram(all_values, bins=edges)   # values above the last edge: above_max
        summary[split] = {
            "patches": len(chunks), "valid_pixels": int(all_values.size),
            "min_cm": float(all_values.min()), "max_cm": float(all_values.max()),
            "mean_cm": float(all_values.mean()),
            "percentiles_cm": {str(q): float(np.percentile(all_values, q)) for q in (1, 50, 99)},
            "histogram": {"edges_cm": edges.round(6).tolist(), "counts": histogram.tolist(),
                          "above_max": int((all_values > roughness.histogram_max_cm).sum())},
            "patches_by_class": dict(sorted(classes[split].items())),
        }
    return {"splits": summary, "scales": roughness.scales, "neighbours": roughness.neighbours,
            "patch_size": roughness.patch_size, "unit": "cm",
            **geometry_stats(geometry),
            "left_out": left_out,
            "skipped": {"total": len(skipped), "files": skipped,
                        "by_reason": dict(sorted(Counter(item["reason"] for item in skipped).items()))}}


def geometry_stats(geometry: list[tuple[str, GroundTruth]]) -> dict:
    """What the built patches' files said about their geometry: the cameras their Intrinsics
    described, and their footprints (none when nothing was built)."""
    return {"cameras": dict(sorted(Counter(truth.camera for _, truth in geometry).items())),
            "footprint_cm": footprints(geometry) if geometry else {}}


def footprints(geometry: list[tuple[str, GroundTruth]]) -> dict:
    """The patches' ground footprints (cm) per crop scale and per class: a wrong depth unit or
    camera shows as footprints that do not grow with the scale, or mm per photo pixel far from
    a close-range photo's."""
    def spread(values: list[float]) -> dict:
        values = np.asarray(values, np.float64)
        return {"patches": int(values.size), "min": float(values.min()), "median": float(np.median(values)),
                "max": float(values.max())}

    by_scale: dict[str, list[float]] = {}
    by_class: dict[str, list[float]] = {}
    for class_name, truth in geometry:   # every built patch has a scale (list_patches)
        if not np.isfinite(truth.footprint_cm):
            continue
        by_scale.setdefault(str(truth.scale), []).append(truth.footprint_cm)
        by_class.setdefault(class_name, []).append(truth.footprint_cm)
    scales = {scale: {**spread(values), "mm_per_photo_pixel": float(np.median(values)) * 10.0 / int(scale)}
              for scale, values in by_scale.items()}
    return {"by_scale": dict(sorted(scales.items(), key=lambda item: int(item[0]))),
            "by_class": {name: spread(values) for name, values in sorted(by_class.items())}}
