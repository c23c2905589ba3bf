"""The held-out camera split: its reader (pairs, what it leaves out, what it refuses), the synthesized
split read back through it, the ground view's projective map on its analytic corners, and the scores
of a network on it."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
import torch
from torch import nn

from src.core.errors import DataError
from src.core.terrain_classes import NUM_TERRAIN_CLASSES, UNLABELLED
from src.data.camera_split import CameraSplitDataset, list_camera_split
from src.data.images import write_jpeg, write_png
from src.data.synthetic.camera_writer import ground_view, write_camera_split
from src.evaluation.camera import camera_scores

SIZE = (16, 32)


def write_pair(root, name, labels, suffix=".png"):
    height, width = labels.shape
    photo = np.full((height, width, 3), 120, np.uint8)
    (write_png if suffix == ".png" else write_jpeg)(root / "images" / f"{name}{suffix}", photo)
    write_png(root / "labels" / f"{name}.png", labels.astype(np.uint8))


def test_pairs_are_read_resized_and_the_files_without_a_pair_counted(tmp_path):
    labels = np.zeros((40, 60), np.uint8)
    labels[:, 30:] = 5
    labels[:10] = UNLABELLED
    write_pair(tmp_path, "b", labels, ".jpg")
    write_pair(tmp_path, "a", labels)
    (tmp_path / "labels" / "a.png").rename(tmp_path / "labels" / "a.PNG")       # any case
    write_png(tmp_path / "labels" / "orphan.png", labels)
    write_png(tmp_path / "images" / "lonely.png", np.zeros((4, 4, 3), np.uint8))
    (tmp_path / "images" / "notes.txt").write_text("not a photo")
    found = list_camera_split(tmp_path)
    assert [name for name, _, _ in found.pairs] == ["a", "b"]
    assert [path.name for path in found.left_out] == ["lonely.png", "notes.txt", "orphan.png"]
    split = CameraSplitDataset(tmp_path, SIZE)
    image, truth = split[1]
    assert image.shape == (3, *SIZE) and image.dtype == torch.float32 and truth.dtype == torch.int64
    # nearest for the labels: only values of the file, the halves where they were
    assert set(truth.unique().tolist()) == {0, 5, UNLABELLED}
    assert (truth[-1, :SIZE[1] // 2] == 0).all() and (truth[-1, SIZE[1] // 2:] == 5).all()
    log = split.describe()
    assert log[0].endswith("2 photos, 3 entries left out (without their pair, or not a photo / label PNG):")
    assert [line.rsplit("/", 1)[-1] for line in log[1:]] == ["lonely.png", "notes.txt", "orphan.png"]


def test_the_labels_are_resized_on_the_pixel_centres_the_photo_is_averaged_over(tmp_path):
    """A 5x downscale: output pixel i averages source pixels 5i .. 5i+4, so its label is source pixel
    5i+2's (plain nearest would take 5i's, half an output pixel up and left)."""
    labels = np.tile((np.arange(160) % 5 == 2).astype(np.uint8) * 5, (80, 1))   # grass at columns 5i + 2
    write_pair(tmp_path, "a", labels)
    _, truth = CameraSplitDataset(tmp_path, SIZE)[0]
    assert (truth == 5).all()


@pytest.mark.parametrize(("damage", "message"), [
    (lambda root: write_png(root / "labels" / "a.png", np.full((40, 60), 9, np.uint8)),
     "labels/a.png: label values [9] outside 0..6"),
    (lambda root: write_png(root / "labels" / "a.png", np.zeros((20, 60), np.uint8)),
     "labels/a.png: labels are 60x20, the photo a.png is 60x40"),
    (lambda root: (root / "images" / "a.png").write_bytes(b"garbage"), "images/a.png"),
    (lambda root: write_jpeg(root / "images" / "a.jpg", np.zeros((40, 60, 3), np.uint8)),
     "a second photo named 'a'"),
])
def test_a_bad_file_is_an_error_naming_it(tmp_path, damage, message):
    write_pair(tmp_path, "a", np.zeros((40, 60), np.uint8))
    damage(tmp_path)
    with pytest.raises(DataError) as raised:
        CameraSplitDataset(tmp_path, SIZE)
    assert message in str(raised.value) and "\n" not in str(raised.value)


def test_a_split_without_a_labelled_pixel_is_refused_when_read(tmp_path):
    write_pair(tmp_path, "a", np.full((40, 60), UNLABELLED, np.uint8))
    with pytest.raises(DataError, match="no labelled pixel in the camera split"):
        CameraSplitDataset(tmp_path, SIZE)


def test_a_root_without_pairs_says_what_it_found(tmp_path):
    with pytest.raises(DataError, match="camera split root does not exist"):
        list_camera_split(tmp_path / "nowhere")
    (tmp_path / "images").mkdir()
    with pytest.raises(DataError, match="no labels/ folder"):
        list_camera_split(tmp_path)
    (tmp_path / "labels").mkdir()
    write_png(tmp_path / "labels" / "x.png", np.zeros((4, 4), np.uint8))
    with pytest.raises(DataError, match=r"no photo with its labels \(0 photos, 1 label files\)"):
        list_camera_split(tmp_path)


def test_the_ground_view_is_a_projective_map_with_the_edges_it_is_given():
    height, width, near, far = 2000, 80, 0.5, 0.2
    sx, sy = ground_view(height, width, near, far)
    # a homography keeps lines straight: each column of the photo sees a straight line of the scene
    for column in (0, 17, width - 1):
        dx, dy = np.diff(sx[:, column]), np.diff(sy[:, column])
        np.testing.assert_allclose(dx[1:] * dy[:-1] - dy[1:] * dx[:-1], 0.0, atol=1e-9)
    # the top row looks at scene row `far` across the whole width, the bottom row at the scene's bottom row,
    # its middle `near` (pixel centres: within half a row or column of the edge values)
    assert (sy[0, 0] + 0.5) / height == pytest.approx(far, abs=1e-3)
    assert (sy[-1, 0] + 0.5) / height == pytest.approx(1.0, abs=1e-3)
    assert (sx[0, -1] - sx[0, 0]) / (width - 1) == pytest.approx(1.0, abs=1e-3)      # scene px per photo px
    assert (sx[-1, -1] - sx[-1, 0]) / (width - 1) == pytest.approx(near, abs=1e-3)
    # the far ground foreshortened, the near magnified: a photo row spans fewer scene rows further down
    steps = np.diff(sy[:, 0])
    assert (steps > 0).all() and (np.diff(steps) < 0).all()
    assert steps[0] / steps[-1] == pytest.approx((1 / near) ** 2, rel=1e-2)     # dt/dv ~ 1 / w(v)^2, w(1) = 1 / near


def test_the_synthesized_split_reads_back_and_is_the_same_bytes_twice(tmp_path, smoke_settings):
    settings = smoke_settings.camera_split
    digests = []
    for run in ("one", "two"):
        written = write_camera_split(tmp_path / run, settings, seed=3)
        digests.append({path.relative_to(tmp_path / run).as_posix(): hashlib.sha256(path.read_bytes()).hexdigest()
                        for path in sorted((tmp_path / run).rglob("*")) if path.is_file()})
    assert digests[0] == digests[1] and len(digests[0]) == 2 * settings.images
    split = CameraSplitDataset(tmp_path / "one", SIZE)
    assert len(split) == settings.images == written["images"] and not split.left_out
    labels = torch.stack([split[i][1] for i in range(len(split))])
    assert labels.max() <= UNLABELLED and (labels < NUM_TERRAIN_CLASSES).any()
    other_seed = write_camera_split(tmp_path / "seed4", settings, seed=4)
    assert other_seed["labelled_pixels"] != written["labelled_pixels"]


class ConstantClass(nn.Module):
    """Predicts `label` everywhere."""

    def __init__(self, label: int):
        super().__init__()
        self.label = label
        self.anchor = nn.Parameter(torch.zeros(1))

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        logits = torch.zeros(images.shape[0], NUM_TERRAIN_CLASSES, *images.shape[2:])
        logits[:, self.label] = 1.0
        return logits


def test_camera_scores_of_a_constant_prediction_are_the_analytic_ones(tmp_path):
    labels = np.full((40, 60), 2, np.uint8)
    labels[:, :15] = 5            # a quarter grass, three quarters stone
    labels[:4] = UNLABELLED       # ignored
    write_pair(tmp_path, "a", labels)
    split = CameraSplitDataset(tmp_path, (40, 60))
    scores = camera_scores(ConstantClass(2), split)
    # stone: IoU = stone pixels / all labelled (every labelled pixel predicted stone); grass: 0
    stone, grass = 36 * 45, 36 * 15
    assert scores["camera_mean_iou"] == pytest.approx((stone / (stone + grass) + 0.0) / 2)
    assert scores["camera_class_average_accuracy"] == pytest.approx((1.0 + 0.0) / 2)
