"""OpenSurfaces release on disk (Bell et al. 2013; docs/data.md). The study takes wood and
metal from here, where ADE20K is sparse (Sec. IV-A.1).

`photos/<id>.jpg`, `photos-labels/<id>.png` and `label-substance-colors.csv` (`substance_id,
substance_name, red_color`). A label PNG is RGB, rendered 1024 px high whatever the photo size, by
the release's process_opensurfaces_release_0.py: R = substance id (0 = unlabelled), G = object-name
id, B = the photo's scene category id on every pixel (a pixel no shape covers is (0, 0, scene)).
Only R is read here."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import cv2
import numpy as np

from src.core.errors import DataError
from src.data.images import read_label_png
from src.data.inventory import AnnotatedImage, read_text, require_directory

SUBSTANCE_CSV = "label-substance-colors.csv"
ASPECT_TOLERANCE = 0.02   # label and photo aspect ratios may differ by rounding of the label width


def read_substances(root: str | Path) -> dict[int, str]:
    """label-substance-colors.csv -> {red value: substance name}."""
    path = Path(root) / SUBSTANCE_CSV
    rows = list(csv.DictReader(io.StringIO(read_text(path, "the substance list"), newline=""),
                               skipinitialspace=True))
    substances: dict[int, str] = {}
    for number, row in enumerate(rows, start=2):
        try:
            substances[int(row["red_color"])] = row["substance_name"].strip()
        except (KeyError, TypeError, ValueError) as error:
            raise DataError(path, f"line {number}: expected columns substance_id, substance_name, "
                                  "red_color") from error
    if not substances:
        raise DataError(path, "no substances listed")
    return substances


def list_photos(root: str | Path) -> tuple[list[AnnotatedImage], list[DataError]]:
    """Every `photos/<id>.jpg` with its `photos-labels/<id>.png`; unpaired files are problems."""
    root = require_directory(root, "OpenSurfaces")
    photos = {path.stem: path for path in sorted((root / "photos").glob("*.jpg"))}
    labels = {path.stem: path for path in sorted((root / "photos-labels").glob("*.png"))}
    samples = [AnnotatedImage("opensurfaces", stem, path, labels[stem])
               for stem, path in photos.items() if stem in labels]
    problems = [DataError(path, "no label PNG for this photo") for stem, path in photos.items()
                if stem not in labels]
    problems += [DataError(path, "label PNG without a photo") for stem, path in labels.items()
                 if stem not in photos]
    if not samples:
        raise DataError(root, "no photos/<id>.jpg with photos-labels/<id>.png")
    return samples, problems


def read_substance_labels(path: str | Path, image_shape: tuple[int, int],
                          substances: dict[int, str]) -> np.ndarray:
    """The substance ids (R channel) of a label PNG, resized nearest-neighbour to the photo size;
    G and B (object name, scene) are not used, so an unlabelled pixel is R = 0 whatever its B.

    The release renders labels 1024 px high, so only the aspect ratio must match the photo."""
    label_rgb = read_label_png(path, channels=3)
    label_height, label_width = label_rgb.shape[:2]
    height, width = image_shape
    if abs(label_width / label_height - width / height) > ASPECT_TOLERANCE * (width / height):
        raise DataError(path, f"label PNG {label_width}x{label_height} does not have the aspect ratio "
                              f"of its photo {width}x{height}")
    substance = label_rgb[..., 0]
    unknown = sorted(set(np.unique(substance).tolist()) - set(substances) - {0})
    if unknown:
        raise DataError(path, f"substance id(s) {unknown[:5]} not in {SUBSTANCE_CSV}")
    return cv2.resize(substance, (width, height), interpolation=cv2.INTER_NEAREST)
