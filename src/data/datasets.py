"""PyTorch views of the built datasets (Sec. IV-A): terrain segmentation (images + Table D.1 labels)
and roughness (GeoMat patches + per-pixel roughness in cm), with the App. C.2 augmentation.

Each split is read into memory once as uint8 / float32 / bool arrays (the datasets are small).
Images come out as float32 3xHxW RGB tensors scaled to [0, 1] (pixel / 255) and nothing more:
no mean/std normalisation happens here, so a network that wants it must do it itself.

Augmentation is reproducible: sample i of epoch e is augmented with
`np.random.default_rng([seed, e, i])`, so the result depends neither on the DataLoader's worker
count nor on the order samples are asked for. Call `set_epoch(e)` before each epoch (with
`persistent_workers=True` the workers keep the epoch they started with)."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from src.core.errors import DataError
from src.data.augmentation import AugmentationSettings, augment, draw
from src.data.images import read_color_image, read_label_png
from src.data.labels import NUM_TERRAIN_CLASSES, TERRAIN_LABELS, UNLABELLED

PHOTOMETRIC = -1    # the variant of a draw with the brightness / contrast change (a new image each time)


def _image_tensor(image: np.ndarray) -> torch.Tensor:
    """HxWx3 uint8 -> 3xHxW float32 in [0, 1]."""
    return torch.from_numpy(np.ascontiguousarray(image.transpose(2, 0, 1), dtype=np.float32) / 255.0)


class _AugmentedSplit(Dataset):
    """Shared part: the split's folder, the sample names and the per-sample random generator."""

    def __init__(self, folder: Path, names: list[str], augmentation: AugmentationSettings | None, seed: int):
        if seed < 0:
            raise ValueError(f"seed must be >= 0, got {seed}")
        self.folder = folder
        self._names = names
        self.augmentation = augmentation
        self.seed = int(seed)
        self.epoch = 0

    @property
    def names(self) -> list[str]:
        """The sample names (file stems), sorted; sample i is names[i]."""
        return list(self._names)

    def __len__(self) -> int:
        return len(self._names)

    def set_epoch(self, epoch: int) -> None:
        """Select the augmentation draw of this epoch (App. C.2 augments afresh every epoch)."""
        if epoch < 0:
            raise ValueError(f"epoch must be >= 0, got {epoch}")
        self.epoch = int(epoch)

    def variant(self, index: int) -> int:
        """Which version of sample `index` this epoch's draw gives: 0 as stored, 1 mirrored left-right,
        2 upside down, 3 both, PHOTOMETRIC with the brightness / contrast change."""
        if self.augmentation is None or not self.augmentation.enabled:
            return 0
        choice = draw(self._rng(index), self.augmentation)
        return PHOTOMETRIC if choice["photometric"] else int(choice["hflip"]) + 2 * int(choice["vflip"])

    def _rng(self, index: int) -> np.random.Generator:
        return np.random.default_rng([self.seed, self.epoch, self._index(index)])

    def _augment(self, index: int, image: np.ndarray, targets: list[np.ndarray]
                 ) -> tuple[np.ndarray, list[np.ndarray]]:
        if self.augmentation is None or not self.augmentation.enabled:
            return image, targets
        return augment(image, targets, self._rng(index), self.augmentation)

    def _index(self, index: int) -> int:
        if not -len(self) <= index < len(self):
            raise IndexError(f"sample {index} is out of range for {len(self)} samples")
        return index % len(self)


class SegmentationArrays(_AugmentedSplit):
    """Images (N, H, W, 3) uint8 with integer labels (N, H, W) held in memory: a segmentation split.

    Item i: (image float32 3xHxW in [0, 1], labels int64 HxW)."""

    def __init__(self, folder: Path, names: list[str], images: np.ndarray, labels: np.ndarray,
                 augmentation: AugmentationSettings | None = None, seed: int = 0):
        super().__init__(folder, names, augmentation, seed)
        self._images, self._labels = images, labels

    def __getitem__(self, index: int) -> tuple[torch.Tensor, torch.Tensor]:
        index = self._index(index)
        image, (labels,) = self._augment(index, self._images[index], [self._labels[index]])
        return _image_tensor(image), torch.from_numpy(labels.astype(np.int64))


class TerrainSegmentationDataset(SegmentationArrays):
    """`root/<split>/images/<name>.png` (RGB) with `root/<split>/labels/<name>.png` (uint8 0..6,
    6 = unlabelled), as build_terrain writes them (Sec. IV-A.1)."""

    def __init__(self, root: str | Path, split: str, augmentation: AugmentationSettings | None = None, seed: int = 0):
        folder = Path(root) / split
        image_dir, label_dir = folder / "images", folder / "labels"
        images = {p.stem: p for p in image_dir.glob("*.png")} if image_dir.is_dir() else {}
        labels = {p.stem: p for p in label_dir.glob("*.png")} if label_dir.is_dir() else {}
        if not images and not labels:
            raise DataError(folder, "no samples (expected images/<name>.png and labels/<name>.png)")
        unpaired = sorted(set(images) ^ set(labels))
        if unpaired:
            side = "labels" if unpaired[0] in images else "images"
            raise DataError(folder, f"{len(unpaired)} unpaired sample(s), e.g. '{unpaired[0]}' has no "
                                    f"{side}/{unpaired[0]}.png")
        names = sorted(images)
        first = read_color_image(images[names[0]])
        image_array = np.empty((len(names), *first.shape), np.uint8)
        label_array = np.empty((len(names), *first.shape[:2]), np.uint8)
        for i, name in enumerate(names):
            image = first if i == 0 else read_color_image(images[name])
            label = read_label_png(labels[name], 1)
            if image.shape != first.shape:
                raise DataError(images[name], f"image is {image.shape[1]}x{image.shape[0]}, the split's first "
                                              f"is {first.shape[1]}x{first.shape[0]}")
            if label.shape != image.shape[:2]:
                raise DataError(labels[name], f"labels are {label.shape[1]}x{label.shape[0]}, the image is "
                                              f"{image.shape[1]}x{image.shape[0]}")
            if label.max() > UNLABELLED:
                raise DataError(labels[name], f"label value {int(label.max())} is outside 0..{UNLABELLED}")
            image_array[i], label_array[i] = image, label
        super().__init__(folder, names, image_array, label_array, augmentation, seed)


class RoughnessDataset(_AugmentedSplit):
    """`root/<split>/<name>.npz` with image (HxWx3 uint8 RGB), roughness (HxW float32 cm, 0 where
    invalid), valid (HxW bool) and class_index, as build_roughness writes them (Sec. IV-A.2).

    Item i: (image float32 3xHxW in [0, 1], roughness float32 HxW in cm, valid bool HxW). Flips
    move image, roughness and valid together; brightness/contrast changes the image only."""

    def __init__(self, root: str | Path, split: str, augmentation: AugmentationSettings | None = None, seed: int = 0):
        folder = Path(root) / split
        paths = sorted(folder.glob("*.npz")) if folder.is_dir() else []
        if not paths:
            raise DataError(folder, "no samples (expected <name>.npz patches)")
        super().__init__(folder, [p.stem for p in paths], augmentation, seed)
        samples = [_read_patch(path) for path in paths]
        shape = samples[0]["image"].shape
        for path, sample in zip(paths, samples, strict=True):
            if sample["image"].shape != shape:
                raise DataError(path, f"image is {sample['image'].shape}, the split's first is {shape}")
        self._images = np.stack([s["image"] for s in samples])
        self._roughness = np.stack([s["roughness"] for s in samples])
        self._valid = np.stack([s["valid"] for s in samples])
        self._class_index = np.array([s["class_index"] for s in samples], np.int64)

    @property
    def class_indices(self) -> np.ndarray:
        """Each patch's GeoMat class index (as stored), in sample order."""
        return self._class_index.copy()

    def __getitem__(self, index: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        index = self._index(index)
        image, (roughness, valid) = self._augment(index, self._images[index],
                                                  [self._roughness[index], self._valid[index]])
        return _image_tensor(image), torch.from_numpy(roughness.copy()), torch.from_numpy(valid.copy())


def _read_patch(path: Path) -> dict[str, np.ndarray]:
    """One roughness .npz, checked for the keys, dtypes and shapes build_roughness writes."""
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = sorted({"image", "roughness", "valid", "class_index"} - set(data.files))
            if missing:
                raise DataError(path, f"missing array(s) {', '.join(missing)}")
            sample = {key: data[key] for key in ("image", "roughness", "valid", "class_index")}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:
        raise DataError(path, f"not a readable .npz ({error})") from error
    image, roughness, valid = sample["image"], sample["roughness"], sample["valid"]
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise DataError(path, f"image must be HxWx3 uint8, found {image.dtype} {image.shape}")
    if roughness.dtype != np.float32 or roughness.shape != image.shape[:2]:
        raise DataError(path, f"roughness must be float32 {image.shape[:2]}, found {roughness.dtype} {roughness.shape}")
    if valid.dtype != np.bool_ or valid.shape != image.shape[:2]:
        raise DataError(path, f"valid must be bool {image.shape[:2]}, found {valid.dtype} {valid.shape}")
    if not np.all(np.isfinite(roughness)):
        raise DataError(path, "roughness holds NaN or infinite values")
    if sample["class_index"].shape != () or sample["class_index"].dtype.kind not in "iu":
        raise DataError(path, f"class_index must be one integer, found {sample['class_index'].dtype} "
                              f"{sample['class_index'].shape}")
    sample["class_index"] = int(sample["class_index"])
    return sample


def load_class_weights(stats_path: str | Path) -> torch.Tensor:
    """The median-frequency weights (App. C.3) from build_terrain's stats.json, as a float32 tensor
    of 6 in label order: sand, wood, stone, metal, road_sidewalk, grass."""
    path = Path(stats_path)
    try:
        stats = json.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise DataError(path, f"cannot read the dataset statistics ({error.strerror})") from error
    except (ValueError, UnicodeDecodeError) as error:
        raise DataError(path, f"not valid JSON ({error})") from error
    weights = stats.get("class_weights") if isinstance(stats, dict) else None
    if not isinstance(weights, dict):
        raise DataError(path, "no 'class_weights' object")
    names = TERRAIN_LABELS[:NUM_TERRAIN_CLASSES]
    missing = [name for name in names if name not in weights]
    if missing:
        raise DataError(path, f"class_weights lacks {', '.join(missing)}")
    values = []
    for name in names:
        value = weights[name]
        if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value) or value < 0:
            raise DataError(path, f"class_weights.{name} = {value!r} is not a finite number >= 0")
        values.append(float(value))
    return torch.tensor(values, dtype=torch.float32)
