"""python -m src.inference: the deployed model on images, folders and videos
as the robot runs it on its camera stream (Sec. V-B/V-C): ROI crop, network, CoM policy, one JSON line
per frame, and one-line errors with nothing written for bad input. Tiny models and inputs built in
tmp_path."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from benchmarks import realtime
from src.core.atomic import write_json
from src.core.config import as_params
from src.deploy.deployed import build_deployed, deployed_metadata, save_deployed
from src.deploy.export import export_onnx
from src.inference.backends import OnnxBackend, PyTorchBackend, open_backend
from src.inference.cli import main
from src.inference.compiled import AheadOfTimeNetwork
from src.inference.overlays import ROUGHNESS_SCALE_MAX_CM, label_overlay, roughness_heatmap
from src.inference.pipeline import FRAME_RECORD_KEYS, Pipeline, crop_roi
from src.inference.sources import Frame
from src.models import build_model
from src.models.weights import save_weights
from src.robot.policy import PolicySettings

REPOSITORY = Path(__file__).resolve().parents[2]
FRAME_SHAPE = (256, 512)         # the robot's reference frame (Sec. V-B)
SMALL = "48x96"                  # a quick network size for tests that are not about the size


@pytest.fixture(scope="module")
def settings(smoke_settings) -> PolicySettings:
    """The policy of a pipeline built by hand: the threshold set (the CLI takes the model's)."""
    return replace(smoke_settings.robot, roughness_threshold_cm=0.3)


def frames(count: int, seed: int = 0, shape: tuple[int, int] = FRAME_SHAPE) -> list[np.ndarray]:
    """Smooth random RGB frames (noise blurred: something a codec keeps close to the original)."""
    rng = np.random.default_rng(seed)
    return [cv2.GaussianBlur(rng.integers(0, 256, (*shape, 3), dtype=np.uint8), (9, 9), 3) for _ in range(count)]


def image_folder(root: Path, count: int = 3) -> Path:
    root.mkdir(parents=True)
    for index, image in enumerate(frames(count)):
        cv2.imwrite(str(root / f"frame_{index:02d}.png"), image)
    return root


def video(path: Path, count: int = 5, rate: float = 30.0) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), rate, FRAME_SHAPE[::-1])
    assert writer.isOpened()
    for image in frames(count, seed=1):
        writer.write(image)
    writer.release()
    return path


def infer(capfd, *args) -> tuple[int, str, str]:
    """main(args) in this process: (exit code, stdout, stderr), captured at the file descriptors, so that
    OpenCV's and FFmpeg's own log lines would show too."""
    try:
        main([str(arg) for arg in args])
        code = 0
    except SystemExit as stopped:
        code = stopped.code
    captured = capfd.readouterr()
    return code, captured.out, captured.err


def records(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "frames.jsonl").read_text().splitlines()]


def check_schema(record: dict) -> None:
    assert tuple(record) == FRAME_RECORD_KEYS
    assert set(record["roughness_cm"]) == {"mean", "p50", "p90", "max", "rough_fraction"}
    assert set(record["decision"]) == {"state", "com_height_m", "support_polygon_m2", "terrain", "reason"}
    assert set(record["latency_ms"]) == {"read", "wait", "network", "policy", "total"}
    latency = record["latency_ms"]
    assert latency["total"] == pytest.approx(latency["wait"] + latency["network"] + latency["policy"], abs=2e-3)
    assert set(record["class_fractions"]) == {"sand", "wood", "stone", "metal", "road_sidewalk", "grass",
                                              "unlabelled"}
    assert sum(record["class_fractions"].values()) == pytest.approx(1.0, abs=1e-3)
    assert record["decision"]["state"] in ("stretched", "bent")
    assert record["latency_ms"]["total"] >= record["latency_ms"]["network"] > 0


# ------------------------------------------------------------------------------------------ the ROI

def test_the_roi_of_a_256x512_frame_is_its_bottom_192x384_crop(settings):
    image = np.arange(256 * 512 * 3, dtype=np.int64).reshape(256, 512, 3)
    roi, box = crop_roi(image, settings)
    assert box == (64, 64, 192, 384)
    assert np.array_equal(roi, image[256 - 192:, 64:64 + 384])
    top, _, height, _ = crop_roi(np.zeros((480, 640, 3)), settings)[1]
    assert top + height == 480 and height == 360        # scaled with the frame, still at the bottom


# ------------------------------------------------------------------------------------- the CLI runs

def test_a_folder_gives_one_json_line_per_image_and_reports_what_it_skipped(deployed, tmp_path, capfd):
    folder = image_folder(tmp_path / "images")
    (folder / "notes.txt").write_text("not an image")
    out = tmp_path / "out"
    code, stdout, stderr = infer(capfd, folder, "--model", deployed / "model.pt", "--out", out)
    assert code == 0, stderr
    lines = records(out)
    assert [line["frame"] for line in lines] == [0, 1, 2]
    assert [line["source"] for line in lines] == ["frame_00.png", "frame_01.png", "frame_02.png"]
    for line in lines:
        check_schema(line)
        assert line["roi"] == [64, 64, 192, 384]
    for index in range(3):
        labels = cv2.imread(str(out / f"{index:06d}_labels.png"))
        heat = cv2.imread(str(out / f"{index:06d}_roughness.png"))
        assert labels.shape == heat.shape == (192, 384, 3)            # the default --size
    run = json.loads((out / "run.json").read_text())
    assert run["frames"] == 3 and run["skipped"] == {"total": 1, "names": ["notes.txt"]}
    assert run["backend"] == "pytorch" and run["size"] == [192, 384]
    assert run["roughness_threshold"] == {"cm": 0.3, "source": f"calibrated on the val split ({deployed / 'model.pt'})"}
    assert "notes.txt" in stderr and "1 entry not an image file" in stderr
    assert len(stdout.strip().splitlines()) == 1 and "3 frame(s)" in stdout


def test_a_video_gives_one_json_line_per_frame_and_streams_them_with_jsonl_stdout(deployed, tmp_path, capfd):
    clip = video(tmp_path / "drive.avi", count=5, rate=15.0)
    out = tmp_path / "out"
    code, stdout, stderr = infer(capfd, clip, "--model", deployed / "model.onnx", "--out", out, "--size", SMALL,
                                 "--jsonl-stdout")
    assert code == 0, stderr
    lines = records(out)
    assert [line["frame"] for line in lines] == [0, 1, 2, 3, 4]
    assert [line["source"] for line in lines] == [0, 1, 2, 3, 4]      # the frame number in the video
    for line in lines:
        check_schema(line)
    assert [json.loads(text) for text in stdout.splitlines()] == lines  # stdout is the JSON lines only
    assert "5 frame(s)" in stderr                                      # and the summary moved to stderr
    run = json.loads((out / "run.json").read_text())
    assert run["backend"] == "onnx" and run["policy_frame_rate_hz"] == 15.0   # the video's own rate


def test_the_default_out_folder_is_outputs_infer_input_name(deployed, tmp_path, capfd, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cv2.imwrite(str(tmp_path / "shot.png"), frames(1)[0])
    code, _, stderr = infer(capfd, "shot.png", "--model", deployed / "model.pt", "--size", SMALL)
    assert code == 0, stderr
    assert len(records(tmp_path / "outputs/infer/shot")) == 1


def test_onnx_and_pytorch_give_the_same_decisions(deployed, tmp_path, capfd):
    clip = video(tmp_path / "drive.avi", count=5)
    results = {}
    for backend in ("pytorch", "onnx"):     # --model names either file; --backend picks the one that runs
        out = tmp_path / backend
        code, _, stderr = infer(capfd, clip, "--model", deployed / "model.pt", "--backend", backend, "--out", out,
                                "--size", SMALL)
        assert code == 0, stderr
        assert json.loads((out / "run.json").read_text())["model"].endswith(".onnx" if backend == "onnx" else ".pt")
        results[backend] = records(out)
    for torch_line, onnx_line in zip(results["pytorch"], results["onnx"], strict=True):
        assert torch_line["decision"] == onnx_line["decision"]
        for name, share in torch_line["class_fractions"].items():
            assert onnx_line["class_fractions"][name] == pytest.approx(share, abs=2e-3)
        for key in ("mean", "p50", "p90", "max"):
            assert onnx_line["roughness_cm"][key] == pytest.approx(torch_line["roughness_cm"][key], abs=1e-4)


@pytest.mark.slow
def test_the_aot_backend_gives_the_pytorch_outputs(deployed):
    """AOTInductor: compiled ahead of time per input size (tens of seconds), the same outputs."""
    eager, ahead = open_backend(deployed / "model.pt", "pytorch"), open_backend(deployed / "model.pt", "aot")
    assert ahead.name == "aot"
    images = np.random.default_rng(0).random((1, 3, 48, 96), dtype=np.float32)
    (labels, roughness), (aot_labels, aot_roughness) = eager.predict(images), ahead.predict(images)
    assert (aot_labels == labels).mean() > 0.999
    assert np.abs(aot_roughness - roughness).max() < 1e-4
    torch.manual_seed(0)
    segmentation = torch.nn.Sequential(torch.nn.Conv2d(3, 6, 3, padding=1), torch.nn.ReLU()).eval()
    x = torch.randn(1, 3, 32, 64)          # one output (a segmentation network's logits): the tensor itself
    with torch.inference_mode():
        logits, aot_logits = segmentation(x), AheadOfTimeNetwork(segmentation)(x)
    assert isinstance(aot_logits, torch.Tensor) and (aot_logits - logits).abs().max() < 1e-5


def test_the_compiled_backend_gives_the_pytorch_decisions(deployed, tmp_path, capfd):
    clip = video(tmp_path / "drive.avi", count=3)
    results = {}
    for backend in ("pytorch", "compiled"):
        out = tmp_path / backend
        code, _, stderr = infer(capfd, clip, "--model", deployed / "model.onnx", "--backend", backend, "--out", out,
                                "--size", SMALL)
        assert code == 0, stderr
        run = json.loads((out / "run.json").read_text())
        assert run["backend"] == backend and run["model"].endswith("model.pt")
        results[backend] = records(out)
    for eager_line, compiled_line in zip(results["pytorch"], results["compiled"], strict=True):
        assert compiled_line["decision"] == eager_line["decision"]
        for key in ("mean", "p50", "p90", "max"):
            assert compiled_line["roughness_cm"][key] == pytest.approx(eager_line["roughness_cm"][key], abs=1e-4)


def test_both_backends_agree_pixel_for_pixel_up_to_rounding(deployed):
    images = np.random.default_rng(3).random((1, 3, 40, 72), dtype=np.float32)
    torch_labels, torch_roughness = PyTorchBackend.load(deployed / "model.pt").predict(images)
    onnx_labels, onnx_roughness = OnnxBackend(deployed / "model.onnx").predict(images)
    assert np.mean(torch_labels != onnx_labels) < 1e-3
    assert np.abs(torch_roughness - onnx_roughness).max() < 1e-4


@pytest.mark.parametrize("size", ["192x384", "64x128", "50x70", "97x33"])
def test_any_network_size_works(deployed, tmp_path, capfd, size):
    cv2.imwrite(str(tmp_path / "shot.png"), frames(1)[0])
    out = tmp_path / "out"
    code, _, stderr = infer(capfd, tmp_path / "shot.png", "--model", deployed / "model.onnx", "--out", out,
                            "--size", size)
    assert code == 0, stderr
    height, width = (int(value) for value in size.split("x"))
    assert cv2.imread(str(out / "000000_labels.png")).shape == (height, width, 3)
    check_schema(records(out)[0])


def test_the_pipeline_drives_the_stateful_policy(settings):
    """A backend that sees rough terrain for 4 frames, then flat: bent after confirm_frames, held after."""

    class Scripted:
        name, network, threshold = "scripted", "none", 0.4

        def __init__(self, roughness: list[float]):
            self.roughness = iter(roughness)

        def predict(self, images):
            height, width = images.shape[2:]
            return np.full((1, height, width), 2), np.full((1, height, width), next(self.roughness), np.float32)

    pipeline = Pipeline(Scripted([1.0] * 4 + [0.0] * 2), settings, (24, 48))
    image = frames(1)[0]
    states = [pipeline.process(Frame(i, i, image, 0.0)).record["decision"] for i in range(6)]
    confirm = settings.confirm_frames
    assert [s["state"] for s in states[:confirm - 1]] == ["stretched"] * (confirm - 1)
    assert [s["state"] for s in states[confirm - 1:]] == ["bent"] * (7 - confirm)   # holds bent on flat
    assert states[0]["terrain"] == "rough" and states[-1]["terrain"] == "flat"


def test_overlays_use_the_report_colours_and_a_fixed_scale():
    from src.report.figures import CLASS_COLOURS

    image = np.zeros((2, 7, 3), np.uint8)
    tinted = label_overlay(image, np.tile(np.arange(7), (2, 1)))
    grass = np.array(CLASS_COLOURS["grass"]) * 0.55
    assert np.abs(tinted[0, 5].astype(float) - grass).max() <= 1
    heat = roughness_heatmap(np.array([[0.0, ROUGHNESS_SCALE_MAX_CM, 5 * ROUGHNESS_SCALE_MAX_CM, np.nan]]))
    assert heat.shape == (1, 4, 3) and heat.dtype == np.uint8
    assert np.array_equal(heat[0, 1], heat[0, 2])             # above the scale: the top colour
    assert np.array_equal(heat[0, 0], heat[0, 3])             # no value: the bottom colour
    assert heat[0, 1].sum() > heat[0, 0].sum()


# --------------------------------------------------------------------------------------- bad input

def _corrupt_image(root: Path) -> Path:
    path = root / "broken.png"
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\x00" * 40)
    return path


def _empty_folder(root: Path) -> Path:
    (root / "empty").mkdir()
    return root / "empty"


def _folder_without_images(root: Path) -> Path:
    (root / "texts").mkdir()
    (root / "texts" / "a.txt").write_text("x")
    return root / "texts"


def _zero_byte_video(root: Path) -> Path:
    (root / "empty.avi").write_bytes(b"")
    return root / "empty.avi"


def _video_without_frames(root: Path) -> Path:
    writer = cv2.VideoWriter(str(root / "none.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (64, 32))
    writer.release()
    return root / "none.avi"


def _random_bytes_video(root: Path) -> Path:
    (root / "noise.mp4").write_bytes(np.random.default_rng(0).bytes(4096))
    return root / "noise.mp4"


BAD_INPUTS = {"corrupt image": _corrupt_image,
              "empty folder": _empty_folder, "folder without images": _folder_without_images,
              "zero-byte video": _zero_byte_video, "video without frames": _video_without_frames,
              "random-bytes video": _random_bytes_video}


@pytest.mark.parametrize("case", list(BAD_INPUTS))
def test_bad_input_is_one_line_exit_1_and_nothing_written(deployed, tmp_path, capfd, case):
    named = BAD_INPUTS[case](tmp_path)
    out = tmp_path / "results" / "run"
    code, stdout, stderr = infer(capfd, named, "--model", deployed / "model.pt", "--out", out, "--size", SMALL)
    assert code == 1
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {named}: "), stderr
    assert not (tmp_path / "results").exists()         # neither the folder nor the parents made for it
    assert "Traceback" not in stderr


def _random_bytes_checkpoint(root: Path) -> Path:
    (root / "noise.pt").write_bytes(np.random.default_rng(0).bytes(2048))
    return root / "noise.pt"


def _segnet_only_checkpoint(root: Path) -> Path:
    save_weights(root / "segnet.pt", build_model("segnet", 6, width=0.125), network="segnet", num_classes=6)
    return root / "segnet.pt"


def _another_class_count(root: Path, smoke_params: dict) -> Path:
    metadata = {**deployed_metadata(as_params(smoke_params)), "num_classes": 5}
    save_deployed(root / "five.pt", build_deployed(metadata), metadata)
    return root / "five.pt"


def _random_bytes_onnx(root: Path) -> Path:
    (root / "model.onnx").write_bytes(np.random.default_rng(0).bytes(2048))
    write_json(root / "summary.json", {"network": "segnet", "num_classes": 6, "confidence_threshold": 0.4})
    return root / "model.onnx"


def _onnx_without_metadata(root: Path, deployed: Path) -> Path:
    (root / "lonely.onnx").write_bytes((deployed / "model.onnx").read_bytes())
    return root / "lonely.onnx"


def _segnet_only_onnx(root: Path) -> Path:
    export_onnx(build_model("segnet", 6, width=0.125), root / "model.onnx", 32, 64)
    write_json(root / "summary.json", {"network": "segnet", "num_classes": 6, "confidence_threshold": 0.4})
    return root / "model.onnx"


BAD_MODELS = {"random-bytes checkpoint": lambda root, params, deployed: _random_bytes_checkpoint(root),
              "segnet-only checkpoint": lambda root, params, deployed: _segnet_only_checkpoint(root),
              "another class count": lambda root, params, deployed: _another_class_count(root, params),
              "random-bytes onnx": lambda root, params, deployed: _random_bytes_onnx(root),
              "onnx without summary.json or model.pt": lambda root, params, deployed: _onnx_without_metadata(
                  root, deployed),
              "segnet-only onnx": lambda root, params, deployed: _segnet_only_onnx(root)}


@pytest.mark.parametrize("case", list(BAD_MODELS))
def test_a_bad_model_is_one_line_exit_1_and_nothing_written(deployed, smoke_params, tmp_path, capfd, case):
    model = BAD_MODELS[case](tmp_path, smoke_params, deployed)
    cv2.imwrite(str(tmp_path / "shot.png"), frames(1)[0])
    out = tmp_path / "results" / "run"
    code, _, stderr = infer(capfd, tmp_path / "shot.png", "--model", model, "--out", out)
    assert code == 1
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {model}: "), stderr
    assert not (tmp_path / "results").exists()


def test_a_backend_whose_file_is_missing_is_named(deployed, tmp_path):
    (tmp_path / "model.pt").write_bytes((deployed / "model.pt").read_bytes())
    with pytest.raises(Exception, match="runs model.onnx, which is not beside it"):
        open_backend(tmp_path / "model.pt", "onnx")


def test_an_out_folder_that_infer_did_not_write_is_not_replaced(deployed, tmp_path, capfd):
    cv2.imwrite(str(tmp_path / "shot.png"), frames(1)[0])
    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "thesis.tex").write_text("keep me")
    code, _, stderr = infer(capfd, tmp_path / "shot.png", "--model", deployed / "model.pt", "--out", precious)
    assert code == 1 and stderr.startswith(f"error: {precious}: ")
    assert (precious / "thesis.tex").read_text() == "keep me"
    # a folder it wrote before is replaced as a whole
    out = tmp_path / "out"
    for _ in range(2):
        assert infer(capfd, tmp_path / "shot.png", "--model", deployed / "model.pt", "--out", out,
                     "--size", SMALL)[0] == 0
    assert len(records(out)) == 1


def _command(module: str, image: Path, deployed: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", module, str(image), "--model", str(deployed / "model.pt"), "--size", SMALL,
            "--out", str(out)]


def _run_from(folder: Path, command: list[str]) -> subprocess.CompletedProcess:
    """`command` run in `folder`, not the repository, which is on PYTHONPATH as an installed package would be."""
    return subprocess.run(command, cwd=folder, capture_output=True, text=True, timeout=120, check=False,
                          env={**os.environ, "PYTHONPATH": str(REPOSITORY)})


def test_the_module_runs_as_a_command(deployed, tmp_path):
    """python -m src.inference from another folder: exit 0 with one summary line, exit 1 with one error line."""
    cv2.imwrite(str(tmp_path / "shot.png"), frames(1)[0])
    done = _run_from(tmp_path, _command("src.inference", tmp_path / "shot.png", deployed, tmp_path / "out"))
    assert done.returncode == 0, done.stderr
    assert len(done.stdout.strip().splitlines()) == 1
    assert len(records(tmp_path / "out")) == 1
    (tmp_path / "bad.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\x00" * 40)   # libpng would log a line itself
    failed = _run_from(tmp_path, _command("src.inference", tmp_path / "bad.png", deployed, tmp_path / "out2"))
    assert failed.returncode == 1
    assert failed.stderr.strip() == f"error: {tmp_path / 'bad.png'}: not a readable image (corrupt or unknown format)"
    assert not (tmp_path / "out2").exists()


def test_the_realtime_benchmark_runs_and_records_every_stage(tmp_path, capsys):
    """`python -m benchmarks.realtime` on a tiny frame: schema and thread records only, never its times."""
    out = tmp_path / "realtime.json"
    result = realtime.main(["--networks", "enet_roughness", "--paths", "folded,onnx", "--reading", "ahead,inline",
                            "--runs", "3", "--warmup", "1", "--size", "32x64", "--frame", "48x96", "--threads", "1",
                            "--out", str(out)])
    assert json.loads(out.read_text()) == result
    assert [(record["path"], record["reading"]) for record in result["records"]] == [
        ("folded", "ahead"), ("folded", "inline"), ("onnx", "ahead"), ("onnx", "inline")]
    for record in result["records"]:
        assert "error" not in record, record
        assert record["frames"] == 3 and set(record["stages"]) == {"read", "wait", "network", "policy"}
        total = record["total"]
        assert total["ms_median"] >= record["stages"]["network"]["ms_median"]
        assert total["ms_median"] <= total["ms_p99"] <= total["ms_max"]
        assert record["p99_within_camera_period"] == (total["ms_p99"] <= 1e3 / 30)
    assert result["threads"] == {"torch": 1, "onnxruntime_intra_op": 1, "opencv": 1}
    assert "vs 30 fps" in capsys.readouterr().out


def test_the_realtime_benchmark_stops_a_path_once_its_time_is_used(tmp_path):
    result = realtime.main(["--networks", "enet_roughness", "--paths", "folded", "--runs", "50", "--warmup", "0",
                            "--max-seconds", "0.001", "--size", "32x64", "--frame", "48x96", "--threads", "1",
                            "--out", str(tmp_path / "realtime.json")])
    assert result["records"][0]["frames"] == 1 and result["max_seconds"] == 0.001
    with pytest.raises(SystemExit, match="unknown network, path or reading 'sideways'"):
        realtime.main(["--reading", "sideways", "--out", str(tmp_path / "x.json")])


def test_params_needs_only_the_robot_section_and_its_errors_name_the_key(deployed, smoke_params, tmp_path, capfd):
    """--params: any YAML file with a robot: section; only that section is checked."""
    import yaml

    cv2.imwrite(str(tmp_path / "shot.png"), frames(1)[0])
    robot = {**smoke_params["robot"], "confirm_frames": 1}
    (tmp_path / "robot.yaml").write_text(yaml.safe_dump({"robot": robot}))
    code, out, err = infer(capfd, tmp_path / "shot.png", "--model", deployed / "model.pt", "--size", SMALL,
                           "--out", tmp_path / "out", "--params", tmp_path / "robot.yaml")
    assert code == 0, err
    assert records(tmp_path / "out")[0]["decision"]["state"] in ("stretched", "bent")
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump({"robot": {**robot, "speed_m_s": 0}}))
    code, _, err = infer(capfd, tmp_path / "shot.png", "--model", deployed / "model.pt", "--out", tmp_path / "out2",
                         "--params", tmp_path / "bad.yaml")
    assert code == 1 and err.strip() == "error: config key robot.speed_m_s: 0.0 must be > 0.0"
    (tmp_path / "none.yaml").write_text("seed: 0\n")
    code, _, err = infer(capfd, tmp_path / "shot.png", "--model", deployed / "model.pt", "--out", tmp_path / "out3",
                         "--params", tmp_path / "none.yaml")
    assert code == 1 and err.strip() == f"error: config key robot: is not set in {tmp_path / 'none.yaml'}"
    assert not (tmp_path / "out2").exists() and not (tmp_path / "out3").exists()


def test_a_model_without_a_calibrated_threshold_needs_one_set(deployed, smoke_params, tmp_path, capfd):
    """robot.roughness_threshold_cm null takes the model's; a model without one is refused before any frame."""
    import yaml

    from src.deploy.deployed import load_deployed, save_deployed

    cv2.imwrite(str(tmp_path / "shot.png"), frames(1)[0])
    model, metadata = load_deployed(deployed / "model.pt")
    save_deployed(tmp_path / "old.pt", model, {k: v for k, v in metadata.items() if k != "roughness_threshold"})
    code, _, err = infer(capfd, tmp_path / "shot.png", "--model", tmp_path / "old.pt", "--size", SMALL,
                         "--out", tmp_path / "out")
    assert code == 1 and err.strip() == (f"error: {tmp_path / 'old.pt'}: holds no calibrated roughness threshold "
                                         "(stage export_model writes one): set robot.roughness_threshold_cm")
    assert not (tmp_path / "out").exists()
    (tmp_path / "robot.yaml").write_text(yaml.safe_dump({"robot": {**smoke_params["robot"],
                                                                    "roughness_threshold_cm": 0.25}}))
    code, _, err = infer(capfd, tmp_path / "shot.png", "--model", tmp_path / "old.pt", "--size", SMALL,
                         "--out", tmp_path / "out", "--params", tmp_path / "robot.yaml")
    assert code == 0, err
    assert json.loads((tmp_path / "out/run.json").read_text())["roughness_threshold"] == {
        "cm": 0.25, "source": "robot.roughness_threshold_cm"}
