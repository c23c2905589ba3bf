"""The held-out camera split: labelled photos from another camera than the training sets', for
evaluation only (Sec. IV-A.1: the study tests on "images collected from mobile RGB cameras"; Sec. IV-B.1
and App. C.1 judge generalisation on them). Stage synthesize_camera writes the embedded default's
(src/data/synthetic/camera_writer.py); `data.camera_root` names a folder of your own.

On disk, under the root:
- images/<name>.jpg, .jpeg or .png: a photo, any size, 8-bit; EXIF orientation is not applied
  (the labels are drawn on the stored pixel grid, as in OpenSurfaces);
- labels/<name>.png: one channel, the photo's size, the study's labels (Table D.1: 0 sand, 1 wood,
  2 stone, 3 metal, 4 road/sidewalk, 5 grass, 6 unlabelled).

Each pair is resized to the size the networks take: area for the photo, and for the labels the
nearest pixel to each output pixel's centre (cv2.INTER_NEAREST_EXACT; plain INTER_NEAREST takes the
top-left source pixel of each output pixel, which shifts the labels by up to half an output pixel
against the area-resized photo). A file without its pair, or of another kind, is counted and reported, not
read; a bad file is an error that names it."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from src.core.errors import DataError
from src.core.terrain_classes import UNLABELLED
from src.data.images import read_color_image, read_label_png
from src.data.inventory import require_directory

PHOTO_SUFFIXES = (".jpg", ".jpeg", ".png")


@dataclass(frozen=True)
class CameraPairs:
    """The photo-label pairs found under a root, and what was left out: entries of images/ and
    labels/ without their pair or of another kind (not a photo, not a label PNG)."""

    pairs: list[tuple[str, Path, Path]]       # (name, photo, labels), sorted by name
    left_out: list[Path]


def list_camera_split(root: str | Path) -> CameraPairs:
    """Pair root/images/<name>.<jpg|jpeg|png> with root/labels/<name>.png; a DataError when the root,
    either folder or every pair is missing, or two photos share a name."""
    root = require_directory(root, "camera split")
    folders = {side: root / side for side in ("images", "labels")}
    for side, folder in folders.items():
        if not folder.is_dir():
            raise DataError(folder, f"no {side}/ folder (a camera split holds images/<name>.jpg and "
                                    "labels/<name>.png)")
    photos, other_photos = _by_name(folders["images"], PHOTO_SUFFIXES, "photo")
    labels, other_labels = _by_name(folders["labels"], (".png",), "label file")
    pairs = [(name, photos[name], labels[name]) for name in sorted(photos.keys() & labels.keys())]
    if not pairs:
        raise DataError(root, f"no photo with its labels ({len(photos)} photos, {len(labels)} label files)")
    left_out = sorted([photos[name] for name in photos.keys() - labels.keys()]
                      + [labels[name] for name in labels.keys() - photos.keys()] + other_photos + other_labels)
    return CameraPairs(pairs, left_out)


def _by_name(folder: Path, suffixes: tuple[str, ...], what: str) -> tuple[dict[str, Path], list[Path]]:
    """The files of `folder` with one of `suffixes` (any case) by name, and every other entry."""
    found: dict[str, Path] = {}
    others = []
    for path in sorted(folder.iterdir()):
        if not (path.is_file() and path.suffix.lower() in suffixes):
            others.append(path)
        elif path.stem in found:
            raise DataError(path, f"a second {what} named '{path.stem}' (also {found[path.stem].name})")
        else:
            found[path.stem] = path
    return found, others


def read_camera_pair(photo_path: Path, label_path: Path, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """One pair at `size` (height, width): (HxWx3 uint8 RGB, HxW uint8 labels 0..6)."""
    photo = read_color_image(photo_path)
    labels = read_label_png(label_path, 1)
    if labels.shape != photo.shape[:2]:
        raise DataError(label_path, f"labels are {labels.shape[1]}x{labels.shape[0]}, the photo "
                                    f"{photo_path.name} is {photo.shape[1]}x{photo.shape[0]}")
    if labels.max() > UNLABELLED:
        outside = sorted(int(v) for v in np.unique(labels[labels > UNLABELLED]))
        raise DataError(label_path, f"label values {outside[:5]} outside 0..{UNLABELLED} (Table D.1)")
    height, width = size
    return (cv2.resize(photo, (width, height), interpolation=cv2.INTER_AREA),
            cv2.resize(labels, (width, height), interpolation=cv2.INTER_NEAREST_EXACT))


class CameraSplitDataset(Dataset):
    """The camera split in memory at `size` (height, width). Item i: (image float32 3xHxW in [0, 1],
    labels int64 HxW), as TerrainSegmentationDataset gives them; `left_out`: the entries not read."""

    def __init__(self, root: str | Path, size: tuple[int, int]):
        found = list_camera_split(root)
        self.root, self.left_out = Path(root), found.left_out
        self.names = [name for name, _, _ in found.pairs]
        read = [read_camera_pair(photo, labels, size) for _, photo, labels in found.pairs]
        self._images = np.stack([photo for photo, _ in read])
        self._labels = np.stack([labels for _, labels in read])
        if not (self._labels != UNLABELLED).any():
            raise DataError(self.root, f"no labelled pixel in the camera split (every label is {UNLABELLED}, "
                                       "unlabelled): no score is defined")

    def __len__(self) -> int:
        return len(self.names)

    def __getitem__(self, index: int) -> tuple[torch.Tensor, torch.Tensor]:
        image = np.ascontiguousarray(self._images[index].transpose(2, 0, 1), dtype=np.float32) / 255.0
        return torch.from_numpy(image), torch.from_numpy(self._labels[index].astype(np.int64))

    def describe(self) -> list[str]:
        """What was read, for a stage's log: the photos, then every entry left out, one line each."""
        head = f"{self.root}: {len(self)} photos" + (
            f", {len(self.left_out)} entries left out (without their pair, or not a photo / label PNG):"
            if self.left_out else "")
        return [head, *(f"  left out: {path}" for path in self.left_out)]
