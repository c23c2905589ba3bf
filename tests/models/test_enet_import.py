"""Import of TimoSaemann/ENet's Caffe model (src/caffe_import/enet.py) on files built in its layout
by tests/models/enet_files.py (no Caffe, no published weights here): the imported ENet(layout="caffe")
against a Caffe forward pass computed from the blobs with plain torch.nn.functional ops (caffe-segnet's
BN, per-channel PReLU, ceil-mode pooling with its mask, the 5x1 / 1x5 with Caffe's pad 1 on both axes,
Upsample by the mask, Deconvolution, SpatialDropout's test-time 1/(1-p)), batch 2 at 48x64, in both
deploy forms; the CLI's checkpoint with --classes 6 through build_segmentation_network; one-line
errors for bad files."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from src.caffe_import import load_caffe, load_caffe_enet, main
from src.core.config import as_settings
from src.core.config.models import ModelsSettings
from src.core.errors import DataError
from src.models.trained import build_segmentation_network
from src.models.weights import read_checkpoint
from tests.models.caffe_files import Spec, input_images
from tests.models.enet_files import enet_specs, write_enet

SIZE = (48, 64)                                       # Caffe runs ENet at multiples of 8: 48x64 -> ... -> 6x8


def caffe_forward(specs: list[Spec], image: torch.Tensor) -> dict[str, torch.Tensor]:
    """Every blob of a Caffe forward pass, layer by layer from the specs (`image`: Caffe's data blob)."""
    def tensor(values) -> torch.Tensor:
        return torch.as_tensor(np.asarray(values, dtype=np.float32))

    blobs = {"data": image}
    for spec in specs:
        if spec.type == "Input":
            continue
        xs, values = [blobs[bottom] for bottom in spec.bottom], spec.values
        x = xs[0]
        if spec.type == "Convolution":                     # conv_layer.cpp: zero padding `pad` on both sides
            bias = None if values["bias"] is None else tensor(values["bias"])
            y = F.conv2d(x, tensor(values["weight"]), bias, stride=values["stride"], padding=values["pad"],
                         dilation=values["dilation"])
        elif spec.type == "Deconvolution":                 # deconv_layer.cpp: stride * (H - 1) + kernel
            y = F.conv_transpose2d(x, tensor(values["weight"]), tensor(values["bias"]), stride=values["stride"])
        elif spec.type == "BN":                            # bn_mode INFERENCE: scale * x + shift
            y = x * tensor(values["scale"]).view(1, -1, 1, 1) + tensor(values["shift"]).view(1, -1, 1, 1)
        elif spec.type == "PReLU":                         # max(0, x) + a_c * min(0, x)
            y = x.clamp(min=0) + tensor(values["slopes"]).view(1, -1, 1, 1) * x.clamp(max=0)
        elif spec.type == "ReLU":
            y = x.clamp(min=0)
        elif spec.type == "Pooling":                       # ceil mode, mask = h * W + w per plane
            y, mask = F.max_pool2d(x, 2, 2, ceil_mode=True, return_indices=True)
            if len(spec.top) > 1:
                blobs[spec.top[1]] = mask
        elif spec.type == "Concat":
            y = torch.cat(xs, dim=1)
        elif spec.type == "Eltwise":
            y = xs[0] + xs[1]
        elif spec.type == "Upsample":                      # scale 2: 2H x 2W, each value at its mask index
            y = F.max_unpool2d(x, xs[1], 2, 2, output_size=(2 * x.shape[-2], 2 * x.shape[-1]))
        elif spec.type == "Python":                        # spatial_dropout.py, phase TEST: x / (1 - p)
            y = x / (1.0 - values["p"])
        else:
            raise AssertionError(spec.type)
        blobs[spec.top[0]] = y
    return blobs


def bgr255(rgb: torch.Tensor) -> torch.Tensor:
    return rgb[:, [2, 1, 0]] * 255.0


def assert_close(got: torch.Tensor, expected: torch.Tensor) -> None:
    scale = float(expected.abs().max())
    assert scale > 0
    torch.testing.assert_close(got, expected, rtol=1e-4, atol=1e-4 * scale)


@pytest.fixture(scope="module")
def images() -> torch.Tensor:
    return input_images(SIZE)


@pytest.fixture(scope="module", params=[False, True], ids=["deploy", "final"])
def files(request, tmp_path_factory):
    specs = enet_specs(SIZE, merged=request.param)
    stem = "enet_deploy_final" if request.param else "enet_deploy"
    return specs, *write_enet(tmp_path_factory.mktemp(stem), specs, stem)


def test_imported_enet_equals_a_caffe_forward_pass_from_the_blobs(files, images):
    specs, prototxt, caffemodel = files
    merged = "final" in prototxt.name
    model, preprocessing, report = load_caffe_enet(prototxt, caffemodel)
    assert preprocessing == "caffe_bgr" and model.input_convention.name == "caffe_bgr"
    assert model.layout_name == "caffe" and not model.training
    assert (report.network, report.layout, report.num_classes, report.classifier_reinitialised) == \
        ("enet", "caffe", 19, False)
    assert report.input_size == SIZE and report.ignored == []
    assert ("none (identity)" in report.batch_norm) == merged and "BN (INFERENCE)" in report.batch_norm
    assert any("1/(1-p)" in note for note in report.notes) != merged
    assert report.tensors == sum(not key.endswith("num_batches_tracked") for key in model.state_dict())
    with torch.no_grad():
        blobs = caffe_forward(specs, bgr255(images))
        got = model(images)                                # RGB in [0, 1]: the model converts
    # Caffe's pad 1 on both axes: the 5x1 gives H - 2 rows and W + 2 columns, the 1x5 H x W again
    assert blobs["conv2_3_1_a"].shape[-2:] == (SIZE[0] // 8 - 2, SIZE[1] // 8 + 2)
    assert blobs["conv2_3_1"].shape[-2:] == (SIZE[0] // 8, SIZE[1] // 8)
    assert got.shape == (2, 19, *SIZE)
    assert_close(got, blobs["deconv6_0_0"])
    assert load_caffe(prototxt, caffemodel, "enet")[0].state_dict().keys() == model.state_dict().keys()


def test_cli_classes_6_and_build_segmentation_network(tmp_path, capsys):
    specs = enet_specs(SIZE)
    prototxt, caffemodel = write_enet(tmp_path / "files", specs)
    out = tmp_path / "checkpoints" / "enet_cityscapes.pt"
    main(["--network", "enet", "--prototxt", str(prototxt), "--caffemodel", str(caffemodel), "--out", str(out),
          "--classes", "6"])
    printed = capsys.readouterr().out.strip().splitlines()
    assert len(printed) == 1 and printed[0].startswith(f"wrote {out}: enet (layout caffe), 6 classes")
    assert "re-initialised; the file has 19" in printed[0]
    checkpoint = read_checkpoint(out)
    assert (checkpoint["network"], checkpoint["layout"], checkpoint["preprocessing"]) == ("enet", "caffe", "caffe_bgr")
    assert checkpoint["model_settings"] == {"preprocessing": "caffe_bgr", "layout": "caffe"}
    assert checkpoint["num_classes"] == 6 and checkpoint["classifier_reinitialised"] is True
    source = checkpoint["source"]
    assert (source["network"], source["prototxt"], source["caffemodel"]) == ("enet", prototxt.name, caffemodel.name)
    assert source["caffemodel_sha256"] == hashlib.sha256(caffemodel.read_bytes()).hexdigest()
    assert source["prototxt_sha256"] == hashlib.sha256(prototxt.read_bytes()).hexdigest()

    imported = load_caffe_enet(prototxt, caffemodel)[0].state_dict()           # the file's 19 classes
    models = as_settings(ModelsSettings, {"segnet": {}, "enet": {"layout": "caffe", "preprocessing": "caffe_bgr"},
                                          "fcn8s": {}})
    network = build_segmentation_network("enet", models, pretrained=str(out))
    for key, tensor in network.state_dict().items():
        if key.startswith("classifier."):
            assert tensor.shape[1 if key.endswith("weight") else 0] == 6
            assert torch.equal(tensor, checkpoint["model"][key])
        else:
            assert torch.equal(tensor, imported[key]), key
    default_layout = as_settings(ModelsSettings, {"segnet": {}, "enet": {}, "fcn8s": {}})
    with pytest.raises(DataError) as raised:
        build_segmentation_network("enet", default_layout, pretrained=str(out))
    message = str(raised.value)
    assert message.startswith(f"{out}: ") and "\n" not in message
    assert message.endswith("set models.enet.layout=caffe models.enet.preprocessing=caffe_bgr")


def _truncated(directory):
    prototxt, caffemodel = write_enet(directory, enet_specs(SIZE))
    caffemodel.write_bytes(caffemodel.read_bytes()[:200_000])
    return prototxt, caffemodel, "caffemodel", "truncated: layer conv"


def _absent(directory):
    return *write_enet(directory, enet_specs(SIZE), skip=("conv2_3_1_a",)), "caffemodel", \
        "layer conv2_3_1_a: absent from the caffemodel"


def _wrong_shape(directory):
    specs = enet_specs(SIZE)
    replace = {"conv1_1_1": [np.zeros((16, 8, 3, 3), np.float32), np.zeros(16, np.float32)]}
    return *write_enet(directory, specs, replace=replace), "caffemodel", "layer conv1_1_1: blob 0 (weights)"


def _unmapped_type(directory):
    specs = enet_specs(SIZE)
    at = next(i for i, spec in enumerate(specs) if spec.name == "conv1_0_0") + 1
    specs.insert(at, Spec("norm1", "LRN", ["conv1_0_0"], ["conv1_0_0"], "lrn_param { local_size: 5 }"))
    return *write_enet(directory, specs), "prototxt", "layer norm1: a LRN layer"


def _wrong_dilation(directory):
    specs = enet_specs(SIZE)
    spec = next(spec for spec in specs if spec.name == "conv2_4_1")
    spec.params = spec.params.replace("dilation: 4", "dilation: 2")
    return *write_enet(directory, specs), "prototxt", "layer conv2_4_1: num_output 32, kernel 3x3, stride 1x1, pad 4x4"


def _training_dropout(directory):
    specs = enet_specs(SIZE)
    spec = next(spec for spec in specs if spec.name == "drop2_1_3")
    spec.params = spec.params.replace("TEST", "TRAIN")
    return *write_enet(directory, specs), "prototxt", "layer drop2_1_3: phase TRAIN"


BAD_FILES = {"truncated caffemodel": _truncated, "layer absent from the caffemodel": _absent,
             "blob of the wrong shape": _wrong_shape, "layer type we cannot map": _unmapped_type,
             "wrong dilation": _wrong_dilation, "training-phase dropout": _training_dropout}


@pytest.mark.parametrize("case", BAD_FILES)
def test_bad_files_are_one_line_errors_and_the_cli_writes_nothing(case, tmp_path, capsys):
    prototxt, caffemodel, culprit, expected = BAD_FILES[case](tmp_path / "files")
    culprit = {"prototxt": prototxt, "caffemodel": caffemodel}[culprit]
    with pytest.raises(DataError) as raised:
        load_caffe_enet(prototxt, caffemodel)
    message = str(raised.value)
    assert "\n" not in message and message.startswith(f"{culprit}: {expected}"), message
    out = tmp_path / "out" / "model.pt"
    with pytest.raises(SystemExit) as exited:
        main(["--network", "enet", "--prototxt", str(prototxt), "--caffemodel", str(caffemodel), "--out", str(out)])
    assert exited.value.code == 1
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1 and captured.err.startswith(f"error: caffe: {culprit}")
    assert not out.parent.exists()
