"""Import of Caffe SegNet / VGG16 weights (the package src/caffe_import/), on files
built in the published layout by tests/models/caffe_files.py (no Caffe, no published weights here):
the converted network against a forward pass computed from the blobs with plain torch.nn.functional
ops (Caffe's BN / BatchNorm / Scale formulas, ceil-mode max-pooling with indices, unpooling to the
recorded size) at an odd size and batch 2, both BN forms, the CLI's checkpoint through
load_pretrained, one-line errors for bad files (hostile ones in a child process under a memory limit
and a timeout), the V1 format, the readers, the parameter limit, and ONNX parity."""

from __future__ import annotations

import hashlib
import os
import resource
import struct
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from src.caffe_import import (
    Identifier,
    load_caffe_segnet,
    load_caffe_vgg16,
    main,
    parse_prototxt,
    read_caffemodel,
    read_prototxt,
)
from src.caffe_import.load import segnet_parameters
from src.caffe_import.prototxt import MAX_DEPTH, MAX_PROTOTXT_BYTES
from src.caffe_import.shapes import MAX_PARAMETERS, implied_sizes
from src.core.errors import DataError
from src.models.segnet import SegNet, load_pretrained
from src.models.weights import read_checkpoint
from tests.models.caffe_files import (
    Spec,
    blob,
    caffemodel,
    delimited,
    input_images,
    prototxt,
    segnet_specs,
    string,
    tag,
    varint,
    vgg16_specs,
    write,
)
from tests.models.enet_files import enet_specs, write_enet

SIZE = (37, 53)                                  # odd at every stage: 37x53 -> 19x27 -> 10x14 -> 5x7 -> 3x4 -> 2x2
ILSVRC_MEAN_BGR = (103.939, 116.779, 123.68)


def caffe_forward(specs: list[Spec], image: torch.Tensor) -> dict[str, torch.Tensor]:
    """The blobs of a Caffe forward pass, layer by layer from the specs, in plain torch.nn.functional
    (`image`: what Caffe's data blob holds, BGR 0-255)."""
    def vector(values) -> torch.Tensor:
        return torch.as_tensor(np.asarray(values, dtype=np.float32)).view(1, -1, 1, 1)

    blobs = {"data": image}
    for spec in specs:
        x, values = blobs[spec.bottom[0]], spec.values
        if spec.type == "Convolution":
            y = F.conv2d(x, torch.as_tensor(values["weight"]), torch.as_tensor(values["bias"]), padding=1)
        elif spec.type == "BN":                                    # bn_mode INFERENCE
            y = x * vector(values["scale"]) + vector(values["shift"])
        elif spec.type == "BatchNorm":                             # use_global_stats (TEST phase)
            y = (x - vector(values["mean"])) / torch.sqrt(vector(values["variance"]) + values["eps"])
        elif spec.type == "Scale":
            y = x * vector(values["gamma"]) + vector(values["beta"])
        elif spec.type == "ReLU":
            y = F.relu(x)
        elif spec.type == "Pooling":
            y, indices = F.max_pool2d(x, 2, 2, ceil_mode=True, return_indices=True)
            if len(spec.top) > 1:
                blobs[spec.top[1]] = indices
        elif spec.type == "Upsample":
            y = F.max_unpool2d(x, blobs[spec.bottom[1]], 2, 2, output_size=values["size"])
        else:                                                      # Softmax, the fc head: not compared
            break
        blobs[spec.top[0]] = y
    return blobs


def bgr255(rgb: torch.Tensor) -> torch.Tensor:
    return rgb[:, [2, 1, 0]] * 255.0


def assert_close(got: torch.Tensor, expected: torch.Tensor) -> None:
    scale = float(expected.abs().max())
    assert scale > 0
    torch.testing.assert_close(got, expected, rtol=1e-4, atol=1e-5 * scale)


@pytest.fixture(scope="module")
def images() -> torch.Tensor:
    return input_images(SIZE)


@pytest.fixture(scope="module")
def bn_files(tmp_path_factory):
    specs = segnet_specs(SIZE, form="BN")
    return specs, *write(tmp_path_factory.mktemp("bn"), specs, SIZE)


def test_converted_segnet_equals_a_forward_pass_from_the_blobs(bn_files, images):
    specs, prototxt, caffemodel = bn_files
    model, preprocessing, report = load_caffe_segnet(prototxt, caffemodel)
    assert preprocessing == "caffe_bgr" and model.input_convention.name == "caffe_bgr"
    assert (report.width, report.num_classes, report.classifier_reinitialised) == (0.125, 11, False)
    assert report.input_size == SIZE and report.batch_norm == ["BN (INFERENCE)"] and report.ignored == ["prob"]
    assert not model.training
    with torch.no_grad():
        expected = caffe_forward(specs, bgr255(images))["conv1_1_D"]
        got = model(images)                                        # RGB in [0, 1]: the model converts
    assert got.shape == (2, 11, *SIZE)
    assert_close(got, expected)


def test_batchnorm_and_scale_form_equals_the_bn_form(bn_files, tmp_path, images):
    """BVLC BatchNorm (mean/var sums over a factor of 4, eps 1e-6, one channel with var 0: below
    PyTorch's eps) + Scale, built to compute what the BN form's scale/shift do."""
    specs = segnet_specs(SIZE, form="BatchNorm")
    assert [s.type for s in specs[:4]] == ["Convolution", "BatchNorm", "Scale", "ReLU"]
    batchnorm, _, report = load_caffe_segnet(*write(tmp_path, specs, SIZE))
    bn, _, _ = load_caffe_segnet(*bn_files[1:])
    assert report.batch_norm == ["BatchNorm+Scale"]
    assert float(batchnorm.encoder[0][0][1].running_var[0]) == 0.0          # the fallback took the eps gap
    with torch.no_grad():
        expected = caffe_forward(specs, bgr255(images))["conv1_1_D"]
        got, reference = batchnorm(images), bn(images)
    assert_close(got, expected)
    assert_close(got, reference)


def test_cli_reinitialises_the_classifier_and_load_pretrained_takes_the_rest(bn_files, tmp_path, capsys):
    _, prototxt, caffemodel = bn_files
    out = tmp_path / "checkpoints" / "segnet6.pt"
    main(["--prototxt", str(prototxt), "--caffemodel", str(caffemodel), "--out", str(out), "--classes", "6"])
    printed = capsys.readouterr().out.strip().splitlines()
    assert len(printed) == 1 and printed[0].startswith(f"wrote {out}") and "re-initialised" in printed[0]
    checkpoint = read_checkpoint(out)
    assert checkpoint["network"] == "segnet" and checkpoint["preprocessing"] == "caffe_bgr"
    assert checkpoint["num_classes"] == 6 and checkpoint["classifier_reinitialised"] is True
    assert checkpoint["width"] == 0.125 and checkpoint["encoder_only"] is False
    source = checkpoint["source"]
    assert (source["prototxt"], source["caffemodel"]) == (prototxt.name, caffemodel.name)
    assert source["caffemodel_sha256"] == hashlib.sha256(caffemodel.read_bytes()).hexdigest()
    assert source["prototxt_sha256"] == hashlib.sha256(prototxt.read_bytes()).hexdigest()

    original, _, _ = load_caffe_segnet(prototxt, caffemodel)                  # the file's 11 classes
    target = SegNet(6, width=0.125, preprocessing="caffe_bgr")
    result = load_pretrained(target, out)
    assert result["left_out"] == []
    imported, state = original.state_dict(), target.state_dict()
    for key, tensor in state.items():
        if key.startswith("classifier."):
            assert tensor.shape[0] == 6 and torch.equal(tensor, checkpoint["model"][key])
        else:
            assert torch.equal(tensor, imported[key]), key


def _truncated(directory):
    prototxt, caffemodel = write(directory, segnet_specs(SIZE), SIZE)
    data = caffemodel.read_bytes()
    caffemodel.write_bytes(data[: len(data) * 3 // 5])
    return prototxt, caffemodel, caffemodel, None


def _random_bytes(directory):
    prototxt, caffemodel = write(directory, segnet_specs(SIZE), SIZE)
    caffemodel.write_bytes(np.random.default_rng(1).bytes(4096))
    return prototxt, caffemodel, caffemodel, None


def _absent_layer(directory):
    return *write(directory, segnet_specs(SIZE), SIZE, skip=("conv3_2",)), "caffemodel", "conv3_2"


def _wrong_shape(directory):
    replace = {"conv2_1": [np.zeros((16, 7, 3, 3), np.float32), np.zeros(16, np.float32)]}
    return *write(directory, segnet_specs(SIZE), SIZE, replace=replace), "caffemodel", "conv2_1"


def _wrong_blob_count(directory):
    return *write(directory, segnet_specs(SIZE), SIZE, replace={"conv1_1_bn": [np.ones((1, 8, 1, 1))]}), \
        "caffemodel", "conv1_1_bn"


def _unknown_type(directory):
    specs = segnet_specs(SIZE)
    at = next(i for i, spec in enumerate(specs) if spec.name == "relu1_1") + 1
    specs.insert(at, Spec("norm1", "LRN", ["conv1_1"], ["conv1_1"], "lrn_param { local_size: 5 }"))
    return *write(directory, specs, SIZE), "prototxt", "norm1"


def _malformed_prototxt(directory):
    prototxt, caffemodel = write(directory, segnet_specs(SIZE), SIZE)
    prototxt.write_text(prototxt.read_text().rstrip().removesuffix("}"))
    return prototxt, caffemodel, "prototxt", "line"


def _upsample_size(directory):
    specs = segnet_specs(SIZE)
    upsample = next(spec for spec in specs if spec.name == "upsample2")
    upsample.params = "upsample_param { scale: 2 }"                        # 2 x 10x14 = 20x28, pool2 saw 19x27
    return *write(directory, specs, SIZE), "prototxt", "upsample2"


def _classifier_blobs(directory, *blobs: bytes):
    """The SegNet files with conv1_1_D's blobs in the caffemodel replaced by `blobs` (BlobProto bytes)."""
    specs = segnet_specs(SIZE)
    prototxt_path, caffemodel_path = write(directory, specs, SIZE)
    layer = string(1, "conv1_1_D") + string(2, "Convolution") + b"".join(delimited(7, item) for item in blobs)
    caffemodel_path.write_bytes(caffemodel(specs, skip=("conv1_1_D",)) + delimited(100, layer))
    return prototxt_path, caffemodel_path


def _shape_only(*dims: int) -> bytes:
    """A BlobProto with a BlobShape of `dims` and no values."""
    return delimited(7, delimited(1, b"".join(varint(dim) for dim in dims)))


def _blob_longer_than_the_file(directory):
    """A data field (BlobProto.data = 5) inside conv1_1_D's blob announcing 2**60 bytes."""
    bogus = _shape_only(11, 8, 3, 3) + tag(5, 2) + varint(2**60) + b"\x00" * 16
    return *_classifier_blobs(directory, bogus, _shape_only(0)), "caffemodel", "conv1_1_D: blob 0"


def _blob_dims_overflow(directory):
    """dims 2**32 x 2**32 with no values: their product overflows int64 to 0, the count of values held."""
    return *_classifier_blobs(directory, _shape_only(2**32, 2**32), _shape_only(0)), "caffemodel", "conv1_1_D: blob 0"


def _binary_prototxt(directory):
    prototxt_path, caffemodel_path = write(directory, segnet_specs(SIZE), SIZE)
    prototxt_path.write_bytes(caffemodel_path.read_bytes()[:4096])
    return prototxt_path, caffemodel_path, "prototxt", "not UTF-8"


def _oversized_prototxt(directory):
    prototxt_path, caffemodel_path = write(directory, segnet_specs(SIZE), SIZE)
    prototxt_path.write_text(prototxt_path.read_text() + "#" * MAX_PROTOTXT_BYTES)
    return prototxt_path, caffemodel_path, "prototxt", "over the limit"


def _input_shape_word(directory):
    prototxt_path, caffemodel_path = write(directory, segnet_specs(SIZE), SIZE)
    dims = "input_dim: 1\ninput_dim: 3\ninput_dim: 37\ninput_dim: 53"
    assert dims in prototxt_path.read_text()
    prototxt_path.write_text(prototxt_path.read_text().replace(dims, "input_shape { dim: 1 dim: 3 dim: tall dim: 53 }"))
    return prototxt_path, caffemodel_path, "prototxt", "input_shape"


def _eps_word(directory):
    specs = segnet_specs(SIZE, form="BatchNorm")
    norm = next(spec for spec in specs if spec.name == "conv1_1_bn")
    norm.params = "batch_norm_param { eps: small }"
    return *write(directory, specs, SIZE), "prototxt", "layer conv1_1_bn: batch_norm_param eps"


def _folder_as_caffemodel(directory):
    prototxt_path, caffemodel_path = write(directory, segnet_specs(SIZE), SIZE)
    caffemodel_path.unlink()
    caffemodel_path.mkdir()
    return prototxt_path, caffemodel_path, "caffemodel", "not a regular file (a folder)"


BAD_FILES = {"truncated caffemodel": _truncated, "random bytes": _random_bytes, "layer absent": _absent_layer,
             "blob of the wrong shape": _wrong_shape, "wrong blob count": _wrong_blob_count,
             "unknown layer type": _unknown_type, "malformed prototxt": _malformed_prototxt,
             "upsample size": _upsample_size, "blob longer than the file": _blob_longer_than_the_file,
             "blob dims overflow": _blob_dims_overflow, "binary prototxt": _binary_prototxt,
             "oversized prototxt": _oversized_prototxt, "folder as caffemodel": _folder_as_caffemodel,
             "input_shape dim a word": _input_shape_word, "eps a word": _eps_word}


@pytest.mark.parametrize("case", BAD_FILES)
def test_bad_files_are_one_line_errors_and_the_cli_writes_nothing(case, tmp_path, capsys):
    prototxt, caffemodel, culprit, layer = BAD_FILES[case](tmp_path / "files")
    culprit = {"prototxt": prototxt, "caffemodel": caffemodel}.get(culprit, culprit)
    with pytest.raises(DataError) as raised:
        load_caffe_segnet(prototxt, caffemodel)
    message = str(raised.value)
    assert "\n" not in message and message.startswith(f"{culprit}: ")
    if case == "truncated caffemodel":
        assert "truncated: layer conv" in message                         # the layer the cut falls in
    elif layer is not None:
        assert layer in message
    out = tmp_path / "out" / "model.pt"
    with pytest.raises(SystemExit) as exited:
        main(["--prototxt", str(prototxt), "--caffemodel", str(caffemodel), "--out", str(out)])
    assert exited.value.code == 1
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1 and captured.err.startswith(f"error: caffe: {culprit}")
    assert not out.parent.exists() or not any(out.parent.iterdir())


REPOSITORY = Path(__file__).resolve().parents[2]
# the child's address space: the CLI with torch needs about 0.7 GiB (measured with one BLAS thread);
# the imports these tests guard against asked for 108 GB and more
MEMORY_LIMIT = 4 * 2**30


def run_bounded_cli(*args: str) -> subprocess.CompletedProcess:
    """`python -m src.models.caffe ARGS` in a child process limited to MEMORY_LIMIT of address space
    and 30 s, with one BLAS / OpenMP thread (so that the limit does not depend on the core count)."""
    def limit_memory() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))

    environment = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "src.models.caffe", *args], cwd=REPOSITORY, env=environment,
                          preexec_fn=limit_memory, capture_output=True, text=True, timeout=30)


def _num_output_bomb(directory):
    prototxt_path, caffemodel_path = write(directory, segnet_specs(SIZE), SIZE)
    prototxt_path.write_text(prototxt_path.read_text().replace("num_output: 8 ", "num_output: 1000000000 ", 1))
    return prototxt_path, caffemodel_path, prototxt_path, "layer conv1_1: 28000000000 parameters, over the limit"


def _width_bomb(directory):
    """conv1_1 within the limit on its own (28 M parameters), but the SegNet its width makes is not."""
    prototxt_path, caffemodel_path = write(directory, segnet_specs(SIZE), SIZE)
    prototxt_path.write_text(prototxt_path.read_text().replace("num_output: 8 ", "num_output: 1000000 ", 1))
    return prototxt_path, caffemodel_path, prototxt_path, "a SegNet of width 15625 (conv1_1: num_output 1000000)"


def _class_count_bomb(directory):
    """A classifier blob of shape 10**9 x 0 x 3 x 3: no values, a billion classes."""
    prototxt_path, caffemodel_path = _classifier_blobs(directory, _shape_only(10**9, 0, 3, 3), _shape_only(0))
    return prototxt_path, caffemodel_path, caffemodel_path, "layer conv1_1_D: blob 0 (weights): shape (1000000000, 0"


def _deep_nesting(directory):
    prototxt_path, caffemodel_path = write(directory, segnet_specs(SIZE), SIZE)
    prototxt_path.write_text("layer {\n" * 200_000)
    return prototxt_path, caffemodel_path, prototxt_path, f"line {MAX_DEPTH + 1}: blocks nested more than {MAX_DEPTH}"


def _fifo_prototxt(directory):
    prototxt_path, caffemodel_path = write(directory, segnet_specs(SIZE), SIZE)
    prototxt_path.unlink()
    os.mkfifo(prototxt_path)
    return prototxt_path, caffemodel_path, prototxt_path, "not a regular file (a named pipe)"


def _fifo_caffemodel(directory):
    prototxt_path, caffemodel_path = write(directory, segnet_specs(SIZE), SIZE)
    caffemodel_path.unlink()
    os.mkfifo(caffemodel_path)
    return prototxt_path, caffemodel_path, caffemodel_path, "not a regular file (a named pipe)"


def _device_caffemodel(directory):
    prototxt_path, _ = write(directory, segnet_specs(SIZE), SIZE)
    return prototxt_path, Path("/dev/zero"), Path("/dev/zero"), "not a regular file (a character device)"


def _enet_class_count_bomb(directory):
    """TimoSaemann's ENet with a classifier (Deconvolution: inputs x classes x 2 x 2) blob of 0 x 10**9 x 2 x 2."""
    specs = enet_specs()
    prototxt_path, caffemodel_path = write_enet(directory, specs)
    layer = string(1, "deconv6_0_0") + string(2, "Deconvolution") + delimited(7, _shape_only(0, 10**9, 2, 2)) \
        + delimited(7, _shape_only(0))
    caffemodel_path.write_bytes(caffemodel(specs, skip=("deconv6_0_0",)) + delimited(100, layer))
    return prototxt_path, caffemodel_path, caffemodel_path, "layer deconv6_0_0: blob 0 (weights): shape (0, 1000000000"


HOSTILE_FILES = {"num_output bomb": (_num_output_bomb, "segnet"), "width bomb": (_width_bomb, "segnet"),
                 "class count bomb": (_class_count_bomb, "segnet"),
                 "ENet class count bomb": (_enet_class_count_bomb, "enet"),
                 "200000 nested blocks": (_deep_nesting, "segnet"), "FIFO prototxt": (_fifo_prototxt, "segnet"),
                 "FIFO caffemodel": (_fifo_caffemodel, "segnet"), "device caffemodel": (_device_caffemodel, "segnet")}


@pytest.mark.parametrize("case", HOSTILE_FILES)
def test_hostile_files_are_refused_before_any_allocation_or_blocking_read(case, tmp_path):
    """The CLI in a child under MEMORY_LIMIT and a timeout: exit 1, one line naming the file and the
    problem, no traceback, nothing at --out."""
    build, network = HOSTILE_FILES[case]
    prototxt_path, caffemodel_path, culprit, problem = build(tmp_path / "files")
    out = tmp_path / "out" / "model.pt"
    result = run_bounded_cli("--prototxt", str(prototxt_path), "--caffemodel", str(caffemodel_path), "--out", str(out),
                             "--network", network)
    assert result.returncode == 1, result.stderr[-2000:]
    assert result.stdout == "" and result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
    assert result.stderr.startswith(f"error: caffe: {culprit}: "), result.stderr
    assert problem in result.stderr, result.stderr
    assert not out.parent.exists()


def test_parser_limits_the_nesting_depth():
    nested = "a {\n" * MAX_DEPTH + "}\n" * MAX_DEPTH
    assert parse_prototxt(nested).message("a").has("a")
    too_deep = rf"^x.prototxt: line {MAX_DEPTH + 1}: blocks nested more than {MAX_DEPTH} deep$"
    with pytest.raises(DataError, match=too_deep):
        parse_prototxt("a {\n" * (MAX_DEPTH + 1) + "}\n" * (MAX_DEPTH + 1), "x.prototxt")
    with pytest.raises(DataError, match=rf"line {MAX_DEPTH + 2}: blocks nested more than"):      # in lists too
        parse_prototxt("a: [\n" + "{ a: [\n" * (MAX_DEPTH + 1), "x.prototxt")


def test_vgg16_at_full_size_is_within_the_parameter_limit(tmp_path):
    """VGG_ILSVRC_16_layers' deploy prototxt (224x224 input, fc6/fc7 4096, fc8 1000): 138,357,544
    parameters, the published count, fc6 alone 102,764,544."""
    specs = vgg16_specs(channels=(64, 128, 256, 512, 512))
    for spec in specs:
        if spec.type == "InnerProduct":
            spec.params = f"inner_product_param {{ num_output: {1000 if spec.name == 'fc8' else 4096} }}"
    path = tmp_path / "VGG_ILSVRC_16_layers_deploy.prototxt"
    path.write_text(prototxt(specs, (224, 224), v1=True))
    sizes = implied_sizes(read_prototxt(path), path)
    assert sum(sizes.parameters.values()) == 138_357_544 < MAX_PARAMETERS
    assert sizes.parameters["fc6"] == 102_764_544 and sizes.channels["pool5"] == 512


@pytest.mark.parametrize(("classes", "width"), [(11, 0.125), (6, 0.5), (12, 1.0)])
def test_segnet_parameters_counts_what_segnet_builds(classes, width):
    model = SegNet(classes, width=width)
    assert segnet_parameters(classes, width) == sum(parameter.numel() for parameter in model.parameters())


def _folder(path: Path) -> None:
    path.mkdir()


def _fifo(path: Path) -> None:
    os.mkfifo(path)


@pytest.mark.parametrize("make", [_folder, _fifo], ids=["folder", "FIFO"])
def test_an_out_that_is_not_a_file_is_refused_before_the_import(make, bn_files, tmp_path, capsys):
    _, prototxt_path, caffemodel_path = bn_files
    out = tmp_path / "model.pt"
    make(out)
    with pytest.raises(SystemExit) as exited:
        main(["--prototxt", str(prototxt_path), "--caffemodel", str(caffemodel_path), "--out", str(out)])
    assert exited.value.code == 1
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1
    assert captured.err.startswith(f"error: caffe: {out}: not a regular file (a ")
    assert sorted(path.name for path in tmp_path.iterdir()) == ["model.pt"]       # no staging file left


def test_an_out_that_is_an_input_is_refused_and_a_checkpoint_is_replaced(tmp_path, capsys):
    prototxt_path, caffemodel_path = write(tmp_path, segnet_specs(SIZE), SIZE)
    weights = caffemodel_path.read_bytes()
    with pytest.raises(SystemExit):
        main(["--prototxt", str(prototxt_path), "--caffemodel", str(caffemodel_path), "--out", str(caffemodel_path)])
    assert capsys.readouterr().err == f"error: caffe: {caffemodel_path}: is the input {caffemodel_path}: --out must " \
                                      "name another file\n"
    assert caffemodel_path.read_bytes() == weights
    out = tmp_path / "model.pt"
    out.write_bytes(b"an older checkpoint")
    main(["--prototxt", str(prototxt_path), "--caffemodel", str(caffemodel_path), "--out", str(out)])
    assert read_checkpoint(out)["network"] == "segnet"


def test_learn_mode_bn_is_refused_unless_asked(tmp_path, images):
    specs = segnet_specs(SIZE)
    for spec in specs:
        if spec.type == "BN":
            spec.params = "bn_param { bn_mode: LEARN }"
    prototxt, caffemodel = write(tmp_path, specs, SIZE)
    with pytest.raises(DataError, match=r"layer conv1_1_bn: bn_mode LEARN"):
        load_caffe_segnet(prototxt, caffemodel)
    model, _, report = load_caffe_segnet(prototxt, caffemodel, learn_bn=True)
    assert report.batch_norm == ["BN (LEARN, gamma/beta only)"] and any("re-estimate" in n for n in report.notes)
    with torch.no_grad():
        assert_close(model(images), caffe_forward(specs, bgr255(images))["conv1_1_D"])


def test_the_classifier_blob_decides_the_class_count(tmp_path):
    """The Cityscapes weights come with the 12-class webdemo prototxt but are an 11-class model."""
    specs = segnet_specs(SIZE)
    classifier = next(spec for spec in specs if spec.name == "conv1_1_D")
    classifier.params = classifier.params.replace("num_output: 11", "num_output: 12")
    model, _, report = load_caffe_segnet(*write(tmp_path, specs, SIZE))
    assert model.num_classes == report.num_classes == 11 and not report.classifier_reinitialised
    assert any("num_output 12 in the prototxt, 11 classes in the caffemodel" in note for note in report.notes)


def test_input_size_comes_from_the_upsample_sizes_without_an_input_shape(tmp_path):
    """segnet_inference.prototxt's pattern: a data layer without a size, upsample_h/w on upsample5 and
    upsample4 only (23x30, 45x60), scale 2 elsewhere: 360x480 follows."""
    specs = segnet_specs((360, 480))
    for spec in specs:
        if spec.name in ("upsample3", "upsample2", "upsample1"):
            spec.params = "upsample_param { scale: 2 }"
    _, _, report = load_caffe_segnet(*write(tmp_path, specs, None))
    assert report.input_size == (360, 480) and "implied" in report.input_source


def test_v1_vgg16_fills_the_encoder_only(tmp_path, images, capsys):
    """VGG_ILSVRC_16_layers' format: V1 `layers` with enum types in both files, legacy 4-D blob shapes
    (biases 1x1x1xC), fc layers after pool5."""
    specs = vgg16_specs()
    prototxt, caffemodel = write(tmp_path, specs, SIZE, stem="vgg16", v1=True, legacy=True)
    assert "type: CONVOLUTION" in prototxt.read_text() and read_caffemodel(caffemodel).v1
    model, preprocessing, report = load_caffe_vgg16(prototxt, caffemodel)
    assert preprocessing == "caffe_bgr_mean" and report.batch_norm == ["none (identity)"]
    assert report.ignored == ["fc6", "relu6", "drop6", "fc7", "relu7", "drop7", "fc8", "prob"]
    mean = torch.tensor(ILSVRC_MEAN_BGR).view(1, 3, 1, 1)
    with torch.no_grad():
        expected = caffe_forward(specs, bgr255(images) - mean)["pool5"]
        x = model.input_convention(images)
        for stage in model.encoder:
            x = F.max_pool2d(stage(x), 2, 2, ceil_mode=True)
    assert_close(x, expected)

    out = tmp_path / "vgg16.pt"
    main(["--prototxt", str(prototxt), "--caffemodel", str(caffemodel), "--out", str(out), "--network", "vgg16"])
    assert "encoder only" in capsys.readouterr().out
    checkpoint = read_checkpoint(out)
    assert checkpoint["encoder_only"] is True and checkpoint["preprocessing"] == "caffe_bgr_mean"
    assert all(key.startswith("encoder.") for key in checkpoint["model"])
    torch.manual_seed(3)
    target = SegNet(6, width=0.125, preprocessing="caffe_bgr_mean")
    before = {k: v.clone() for k, v in target.state_dict().items()}
    load_pretrained(target, out)
    for key, tensor in target.state_dict().items():
        expected = model.state_dict()[key] if key.startswith("encoder.") else before[key]
        assert torch.equal(tensor, expected), key


def test_blob_encodings_read_alike(tmp_path):
    """Packed, unpacked (one fixed32 per value), double_data and the legacy 4-D shape."""
    values = (np.arange(24, dtype=np.float32) * 0.5 - 3).reshape(2, 3, 2, 2)
    variants = {"packed": {}, "unpacked": {"packed": False}, "double": {"double": True}, "legacy": {"legacy": True}}
    layers = b"".join(delimited(100, string(1, name) + string(2, "Convolution") + delimited(7, blob(values, **kind)))
                      for name, kind in variants.items())
    bias = blob(values[0, 0, 0], legacy=True)                              # a bias as Caffe wrote it: 1x1x1xC
    bias = delimited(100, string(1, "bias") + string(2, "Convolution") + delimited(7, bias))
    path = tmp_path / "blobs.caffemodel"
    path.write_bytes(string(1, "blobs") + layers + bias)
    model = read_caffemodel(path)
    assert model.name == "blobs" and not model.v1
    for name in variants:
        assert np.array_equal(model.layers[name].blobs[0].array(), values), name
    assert model.layers["bias"].blobs[0].shape == (1, 1, 1, 2)


def test_unpacked_values_are_read_in_order_without_an_array_each(tmp_path):
    """Packed chunks and unpacked values (one fixed32 field each) mixed in one blob, in file order; 100,000
    unpacked values take about the file's size to read (an array per value took some 30 times)."""
    values = np.arange(100_000, dtype=np.float32)
    fixed = b"".join(tag(5, 5) + struct.pack("<f", value) for value in values[1000:-1000])
    mixed = (delimited(7, delimited(1, varint(values.size))) + delimited(5, values[:1000].tobytes()) + fixed
             + delimited(5, values[-1000:].tobytes()))
    path = tmp_path / "unpacked.caffemodel"
    path.write_bytes(string(1, "unpacked") + delimited(100, string(1, "c") + string(2, "Convolution")
                                                       + delimited(7, mixed)))
    tracemalloc.start()
    try:
        model = read_caffemodel(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert np.array_equal(model.layers["c"].blobs[0].array(), values)
    assert peak < 4 * path.stat().st_size


def test_prototxt_parser_reads_the_text_format():
    document = parse_prototxt("""# a comment
name: "net"   # after a value
layer { name: 'a\\'b' type: "Conv" "olution"  convolution_param: { num_output: 0x10 pad: [1, 1] } }
layers < name: "v1" type: CONVOLUTION >
input_dim: 1; input_dim: -3,
eps: 1e-5 flag: true ratio: .5f low: -inf
""")
    layer = document.message("layer")
    assert document.get("name") == "net" and layer.get("name") == "a'b" and layer.get("type") == "Convolution"
    assert layer.message("convolution_param").get("num_output") == 16
    assert layer.message("convolution_param").all("pad") == [1, 1]
    kind = document.message("layers").get("type")
    assert isinstance(kind, Identifier) and kind == "CONVOLUTION"
    assert document.all("input_dim") == [1, -3] and document.get("eps") == 1e-5
    assert document.get("flag") == "true" and document.get("ratio") == 0.5 and document.get("low") == float("-inf")
    with pytest.raises(DataError, match=r"^x.prototxt: line 2: the block opened on line 1 is never closed$"):
        parse_prototxt('layer { name: "x"\n', "x.prototxt")
    with pytest.raises(DataError, match=r"line 1: expected ':' or '\{' after 'name'"):
        parse_prototxt('name "x"', "x.prototxt")


def test_onnx_export_of_the_converted_model_matches(bn_files, tmp_path, images):
    pytest.importorskip("onnxruntime")
    from src.deploy.export import export_onnx, onnx_differences

    model, _, _ = load_caffe_segnet(*bn_files[1:])
    path = export_onnx(model, tmp_path / "segnet.onnx", *SIZE, batch=2)
    difference = onnx_differences(model, path, images)["logits"]
    with torch.no_grad():
        scale = float(model(images).abs().max())
    assert float(difference.max()) < 1e-4 * scale
