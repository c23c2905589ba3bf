"""python -m src.inference on hostile input: a user's files in --out survive, garbage never reaches the
policy (non-finite models, damaged frames, sizes out of range), size bombs and named pipes give one
line with bounded memory, a folder's bad images are counted while its good ones are processed, and
every error is one escaped line."""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from src.core.atomic import write_json
from src.core.owned_folder import MANIFEST
from src.deploy.deployed import load_deployed, save_deployed
from src.deploy.export import export_onnx
from src.models.fold import fold_batchnorm
from tests.data.test_images import png_declaring
from tests.inference.test_infer import SMALL, frames, image_folder, infer, records, video

REPOSITORY = Path(__file__).resolve().parents[2]
MEMORY_LIMIT = 4 << 30       # address space for a CLI run in a subprocess: torch and a tiny model need < 2 GiB


def one_line(stderr: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr
    return lines[0]


def run_bounded(*args, timeout: float = 120.0) -> subprocess.CompletedProcess:
    """python -m src.inference ARGS in a subprocess limited to MEMORY_LIMIT of address space: a size bomb
    that is decoded or allocated fails there with MemoryError instead of filling the machine."""
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))

    return subprocess.run([sys.executable, "-m", "src.inference", *map(str, args)], cwd=REPOSITORY,
                          capture_output=True, text=True, timeout=timeout, preexec_fn=limit,
                          env={**os.environ, "PYTHONPATH": str(REPOSITORY)}, check=False)


def shot(folder: Path, name: str = "shot.png") -> Path:
    cv2.imwrite(str(folder / name), frames(1)[0])
    return folder / name


# --------------------------------------------------------------------------- a user's files survive

@pytest.mark.parametrize("ours", ["frames.jsonl", "run.json"])
def test_a_users_files_in_out_survive_even_beside_a_file_of_ours(deployed, tmp_path, capfd, ours):
    image = shot(tmp_path)
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("keep me")
    (out / ours).write_text("{}\n")         # a file named like ours does not make the folder ours
    code, _, stderr = infer(capfd, image, "--model", deployed / "model.pt", "--out", out, "--size", SMALL)
    assert code == 1
    assert one_line(stderr).startswith(f"error: {out}: holds 2 entries src.inference did not write")
    assert "--force" in stderr
    assert sorted(entry.name for entry in out.iterdir()) == sorted(["thesis.tex", ours])


def test_force_replaces_only_the_commands_own_files(deployed, tmp_path, capfd):
    folder = image_folder(tmp_path / "images", count=3)
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("keep me")
    (out / "notes").mkdir()
    (out / "notes" / "a.txt").write_text("and me")
    model = deployed / "model.pt"
    assert infer(capfd, folder, "--model", model, "--out", out, "--size", SMALL, "--force")[0] == 0
    assert len(records(out)) == 3 and (out / "000002_labels.png").is_file()
    assert (out / "thesis.tex").read_text() == "keep me" and (out / "notes" / "a.txt").read_text() == "and me"
    # a second forced run with fewer frames removes the frames of the first, and only those
    (folder / "frame_02.png").unlink()
    assert infer(capfd, folder, "--model", model, "--out", out, "--size", SMALL, "--force")[0] == 0
    assert len(records(out)) == 2 and not (out / "000002_labels.png").exists()
    assert (out / "thesis.tex").read_text() == "keep me" and (out / "notes" / "a.txt").is_file()
    assert not [entry for entry in out.iterdir() if entry.name.startswith(".tsre-staging-")]
    # without --force the folder is still refused: the user's files are not ours
    code, _, stderr = infer(capfd, folder, "--model", model, "--out", out, "--size", SMALL)
    assert code == 1 and "holds 2 entries" in one_line(stderr)


def test_a_folder_the_command_wrote_is_replaced_whole_by_its_manifest(deployed, tmp_path, capfd):
    folder = image_folder(tmp_path / "images", count=2)
    out = tmp_path / "out"
    model = deployed / "model.pt"
    assert infer(capfd, folder, "--model", model, "--out", out, "--size", SMALL)[0] == 0
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["written_by"] == "src.inference"
    assert sorted(manifest["names"]) == sorted(entry.name for entry in out.iterdir() if entry.name != MANIFEST)
    (folder / "frame_01.png").unlink()
    assert infer(capfd, folder, "--model", model, "--out", out, "--size", SMALL)[0] == 0
    assert sorted(entry.name for entry in out.iterdir()) == sorted(
        [MANIFEST, "frames.jsonl", "run.json", "000000_labels.png", "000000_roughness.png"])
    assert not [entry for entry in tmp_path.iterdir() if ".tmp-" in entry.name or ".old-" in entry.name]


# ------------------------------------------------------------------- garbage never reaches the policy

def _nan_weights(root: Path, deployed: Path) -> Path:
    model, metadata = load_deployed(deployed / "model.pt")
    with torch.no_grad():
        next(model.parameters()).fill_(float("nan"))
    save_deployed(root / "nan.pt", model, metadata)
    return root / "nan.pt"


def _infinite_outputs(root: Path, deployed: Path) -> Path:
    model, metadata = load_deployed(deployed / "model.pt")
    with torch.no_grad():                  # every weight finite, the activations overflow float32
        for parameter in model.roughness.parameters():
            parameter.mul_(1e30)
    save_deployed(root / "huge.pt", model, metadata)
    return root / "huge.pt"


def _nan_onnx(root: Path, deployed: Path) -> Path:
    model, metadata = load_deployed(_nan_weights(root, deployed))
    export_onnx(fold_batchnorm(model), root / "model.onnx", 48, 96, dynamic=True)
    write_json(root / "summary.json", metadata)
    (root / "nan.pt").unlink()
    return root / "model.onnx"


@pytest.mark.parametrize("make", [_nan_weights, _infinite_outputs, _nan_onnx], ids=lambda make: make.__name__[1:])
def test_a_model_whose_weights_or_outputs_are_not_finite_is_refused_at_load(deployed, tmp_path, capfd, make):
    model = make(tmp_path, deployed)
    out = tmp_path / "results"
    code, _, stderr = infer(capfd, shot(tmp_path), "--model", model, "--out", out, "--size", SMALL)
    assert code == 1
    line = one_line(stderr)
    assert line.startswith(f"error: {model}: ") and "not finite" in line
    assert not out.exists()


def test_a_folder_processes_its_good_images_and_counts_the_bad_ones(deployed, tmp_path, capfd):
    folder = image_folder(tmp_path / "images", count=4)
    (folder / "frame_01.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\x00" * 40)     # corrupt
    cv2.imwrite(str(folder / "frame_02.png"), frames(1)[0][:8, :8])               # 8x8: below the floor
    os.mkfifo(folder / "pipe.png")                                                 # would block if opened
    out = tmp_path / "out"
    code, stdout, stderr = infer(capfd, folder, "--model", deployed / "model.pt", "--out", out, "--size", SMALL)
    assert code == 1
    assert one_line(stderr).startswith(f"error: {folder}: 3 of 5 frames dropped (frame frame_01.png: ")
    assert [record["source"] for record in records(out)] == ["frame_00.png", "frame_03.png"]
    run = json.loads((out / "run.json").read_text())
    assert run["frames"] == 2 and run["dropped"]["total"] == 3
    assert [item["source"] for item in run["dropped"]["frames"]] == ["frame_01.png", "frame_02.png", "pipe.png"]
    assert "not a regular file (a named pipe)" in run["dropped"]["frames"][2]["problem"]
    assert "3 frame(s) dropped" in stdout
    # --allow-drops: the same outputs, exit 0
    assert infer(capfd, folder, "--model", deployed / "model.pt", "--out", out, "--size", SMALL,
                 "--allow-drops")[0] == 0
    assert len(records(out)) == 2


def _damaged_in_the_middle(path: Path) -> Path:
    clean = video(path.with_name("clean.avi"), count=6)
    data = bytearray(clean.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 2000] = np.random.default_rng(0).bytes(2000)
    path.write_bytes(bytes(data))
    return path


def test_a_video_damaged_in_the_middle_drops_counted_frames_and_keeps_the_rest(deployed, tmp_path, capfd):
    clip = _damaged_in_the_middle(tmp_path / "damaged.avi")
    out = tmp_path / "out"
    code, _, stderr = infer(capfd, clip, "--model", deployed / "model.pt", "--out", out, "--size", SMALL)
    assert code == 1
    assert "frames dropped" in one_line(stderr)
    run = json.loads((out / "run.json").read_text())
    assert run["dropped"]["total"] >= 1 and run["frames"] + run["dropped"]["total"] == 6
    sources = [record["source"] for record in records(out)]
    assert sources[0] == 0 and sources[-1] == 5          # the frames after the damage are used
    assert infer(capfd, clip, "--model", deployed / "model.pt", "--out", out, "--size", SMALL,
                 "--allow-drops")[0] == 0


def test_a_truncated_jpeg_and_a_tiny_image_are_one_line_errors(deployed, tmp_path, capfd):
    ok, encoded = cv2.imencode(".jpg", frames(1)[0])
    cut = tmp_path / "cut.jpg"
    cut.write_bytes(encoded.tobytes()[:len(encoded) // 2] + b"\xff\xd9")
    tiny = shot(tmp_path, "tiny.png")
    cv2.imwrite(str(tiny), frames(1)[0][:1, :1])
    for image, problem in ((cut, "corrupt or truncated JPEG"), (tiny, "a 1x1 frame")):
        code, _, stderr = infer(capfd, image, "--model", deployed / "model.pt", "--out", tmp_path / "o")
        assert code == 1 and one_line(stderr).startswith(f"error: {image}: ") and problem in stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("size", ["1x1", "31x384", "99999x99999", "192x4097"])
def test_the_network_size_has_a_floor_and_a_ceiling(deployed, tmp_path, capfd, size):
    code, _, stderr = infer(capfd, shot(tmp_path), "--model", deployed / "model.pt", "--size", size)
    assert code == 2
    assert one_line(stderr).startswith("error: python -m src.inference: argument --size: each side must be within "
                                       "32..2048")


# --------------------------------------------------------------------------- bounded resources

def test_an_image_that_declares_a_huge_size_is_refused_from_its_header_with_bounded_memory(deployed, tmp_path):
    bomb = tmp_path / "bomb.png"
    bomb.write_bytes(png_declaring(30000, 30000))
    done = run_bounded(bomb, "--model", deployed / "model.pt", "--out", tmp_path / "out", "--size", SMALL)
    assert done.returncode == 1
    assert one_line(done.stderr) == (f"error: {bomb}: declares 30000x30000 pixels, more than the limit of "
                                     "100000000 (max_pixels)")
    assert not (tmp_path / "out").exists()


def test_a_named_pipe_as_input_is_refused_at_once(deployed, tmp_path):
    pipe = tmp_path / "x.png"
    os.mkfifo(pipe)
    done = run_bounded(pipe, "--model", deployed / "model.pt", "--size", SMALL, timeout=60)
    assert done.returncode == 1
    assert one_line(done.stderr) == f"error: {pipe}: not a regular file (a named pipe)"


# ------------------------------------------------------------------------------ one escaped line

def test_a_file_name_with_a_newline_cannot_forge_a_second_line(deployed, tmp_path, capfd):
    forged = tmp_path / "a.png\nerror: everything is fine"
    forged.write_bytes(b"not an image")
    code, _, stderr = infer(capfd, forged, "--model", deployed / "model.pt")
    assert code == 1
    assert "a.png\\nerror: everything is fine" in one_line(stderr)


def test_debug_adds_the_traceback(deployed, tmp_path, capfd, monkeypatch):
    monkeypatch.setenv("TSRE_DEBUG", "0")       # --debug sets it to 1 for the process; restored after the test
    code, _, stderr = infer(capfd, tmp_path / "missing.png", "--model", deployed / "model.pt", "--debug")
    assert code == 1
    assert stderr.startswith(f"error: {tmp_path / 'missing.png'}: no such file or folder\n")
    assert "Traceback" in stderr


def test_a_folder_or_a_named_pipe_as_model_or_params_is_named_for_what_it_is(deployed, tmp_path, capfd):
    image, pipe = shot(tmp_path), tmp_path / "pipe"
    os.mkfifo(pipe)
    cases = ((["--model", deployed], f"error: {deployed}: is a folder: name the model file in it"),
             (["--model", pipe], f"error: {pipe}: not a regular file (a named pipe)"),
             (["--model", deployed / "model.pt", "--params", pipe],
              f"error: {pipe}: not a regular file (a named pipe)"))
    for arguments, line in cases:
        code, _, stderr = infer(capfd, image, *arguments, "--out", tmp_path / "out")
        assert code == 1 and one_line(stderr).startswith(line)


class _RunsCode:
    def __reduce__(self):
        return (os.system, ("touch ran-code",))


def test_a_pickle_that_would_run_code_is_one_line_with_no_library_warning_before_it(tmp_path, capfd, monkeypatch):
    import pickle

    monkeypatch.chdir(tmp_path)
    evil = tmp_path / "evil.pt"
    evil.write_bytes(pickle.dumps({"model": _RunsCode()}))
    code, _, stderr = infer(capfd, shot(tmp_path), "--model", evil, "--out", tmp_path / "out")
    assert code == 1
    assert one_line(stderr).startswith(f"error: {evil}: not a PyTorch checkpoint: the safe loader refused it")
    assert not (tmp_path / "ran-code").exists()
