"""Reliability, the fast cases: bad config, bad checkpoints, unusable datasets, odd paths,
failing writes, and a scan for code that could run what the pipeline reads. Each failure is one line
that names the file or the key. (The pipeline-level cases are in test_reproducibility.py; the
per-file bad-input cases in test_bad_input.py.)"""

from __future__ import annotations

import ast
import errno
import io
import pickle
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from src import params as params_module
from src.core.config import as_params
from src.core.errors import DataError
from src.core.stage import run_stage
from src.data.build_roughness import build_roughness_dataset
from src.models.enet import ENet
from src.models.segnet import SegNet
from src.models.weights import load_weights, read_checkpoint

REPOSITORY = Path(__file__).resolve().parents[2]


def _one_line(text: str) -> str:
    lines = text.strip().splitlines()
    assert len(lines) == 1, text
    assert "Traceback" not in text
    return lines[0]


# --- configuration -----------------------------------------------------------------------------

@pytest.fixture
def compose(tmp_path, monkeypatch, capsys):
    """`python -m src.params <overrides>` writing to a params.yaml of its own; returns (exit code, stderr)."""
    target = tmp_path / "params.yaml"
    target.write_text("previous: true\n")
    monkeypatch.setattr(params_module, "REPOSITORY_PARAMS", target)

    def main(*overrides: str) -> tuple[int, str]:
        try:
            params_module.main(list(overrides))
        except SystemExit as stop:
            assert target.read_text() == "previous: true\n", "params.yaml was rewritten"
            return int(stop.code), capsys.readouterr().err
        return 0, capsys.readouterr().err

    return main


@pytest.mark.parametrize("override, named", [
    ("foo=1", "'foo'"),                                                        # unknown key
    ("segmentation_training.lerning_rate=0.1", "'segmentation_training.lerning_rate'"),   # a typo, nested
    ("data=nonexistent", "'data/nonexistent' (available: real, synthetic)"),  # unknown group option
    ("profile=tiny", "'profile/tiny'"),
])
def test_unknown_config_key_or_group_option_is_one_line_naming_it(compose, override, named):
    code, stderr = compose("profile=smoke", override)
    assert code == 1
    assert named in _one_line(stderr) and _one_line(stderr).startswith("error: params: ")


@pytest.mark.parametrize("override, key", [
    ("segmentation_training.learning_rate=-0.001", "segmentation_training.learning_rate"),
    ("optimizers.adam.learning_rate=0", "optimizers.adam.learning_rate"),
    ("inference.confidence_threshold=1.5", "inference.confidence_threshold"),
    ("inference.confidence_threshold=-0.1", "inference.confidence_threshold"),
    ("roughness.neighbours=2", "roughness.neighbours"),
    ("inference.confidence_threshold=high", "inference.confidence_threshold"),
])
def test_value_out_of_range_is_refused_when_composing(compose, override, key):
    code, stderr = compose(override)
    assert code == 1 and f"config key {key}: " in _one_line(stderr)


def test_value_out_of_range_in_params_yaml_stops_a_stage_before_it_runs(tmp_path, smoke_params, capsys):
    """params.yaml edited by hand (or composed by `dvc exp run -S`, which does not go through
    src.params): run_stage checks the ranges before calling the stage."""
    params = {**smoke_params, "inference": {"confidence_threshold": 2.0}}
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    called = []
    with pytest.raises(SystemExit) as stop:
        run_stage("evaluate", called.append, tmp_path / "params.yaml")
    assert stop.value.code == 1 and not called
    assert _one_line(capsys.readouterr().err) == (
        "error: evaluate: config key inference.confidence_threshold: 2.0 must be within [0.0, 1.0]")


@pytest.mark.parametrize("edit, line", [
    (lambda p: p["robot"]["roi"].update(extra=1),
     "config key robot.roi.extra: unknown key (known: top, left, height, width)"),
    (lambda p: p["traverse"].update(batch_size="many"),
     "config key traverse.batch_size: Value 'many' of type 'str' could not be converted to Integer"),
    (lambda p: p.pop("evaluate"),
     "config key evaluate: is not set (missing, or ??? in conf/): set it, e.g. python -m src.params evaluate=..."),
])
def test_a_wrong_type_unknown_or_missing_key_in_params_yaml_is_one_line_naming_it(tmp_path, smoke_params, capsys,
                                                                                  edit, line):
    params = yaml.safe_load(yaml.safe_dump(smoke_params))
    edit(params)
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    with pytest.raises(SystemExit) as stop:
        run_stage("evaluate", print, tmp_path / "params.yaml")
    assert stop.value.code == 1 and _one_line(capsys.readouterr().err) == f"error: evaluate: {line}"


def test_the_committed_profiles_pass_the_schema():
    for profile in ("smoke", "default", "thesis"):
        as_params(yaml.safe_load(params_module.compose_params([f"profile={profile}"])))


def test_roughness_neighbours_below_three_in_the_dataset_builder(raw_root, smoke_params, tmp_path, monkeypatch,
                                                                 capsys):
    """The stage build_roughness refuses it before building anything."""
    from stages.build_roughness import build_roughness

    monkeypatch.chdir(tmp_path)
    params = {**smoke_params, "data": {**smoke_params["data"], "geomat_root": str(raw_root / "geomat")},
              "roughness": {**smoke_params["roughness"], "neighbours": 2}}
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    with pytest.raises(SystemExit) as stop:
        run_stage("build_roughness", build_roughness, tmp_path / "params.yaml")
    assert stop.value.code == 1 and "config key roughness.neighbours: " in _one_line(capsys.readouterr().err)
    assert not (tmp_path / "data").exists()


# --- checkpoints -------------------------------------------------------------------------------

def test_checkpoint_of_another_network_or_class_count_names_the_file_and_tensor(tmp_path):
    torch.save({"model": ENet(6).state_dict()}, tmp_path / "enet.pt")
    torch.save({"model": SegNet(7, width=0.125).state_dict()}, tmp_path / "seven.pt")
    with pytest.raises(DataError, match=r"enet.pt: not weights of this segnet: \S"):
        load_weights(tmp_path / "enet.pt", SegNet(6, width=0.125), "segnet")
    with pytest.raises(DataError, match=r"seven.pt: not weights of this segnet: .* is \(7, .*expected \(6, "):
        load_weights(tmp_path / "seven.pt", SegNet(6, width=0.125), "segnet")


class _Exploit:
    """Unpickling this would create the marker file."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


@pytest.mark.parametrize("kind", ["random bytes", "pickle with code", "torch.save with code", "empty", "truncated"])
def test_a_file_that_is_not_a_checkpoint_is_refused_and_never_executed(tmp_path, kind):
    marker, path = tmp_path / "pwned", tmp_path / "checkpoints" / "last.pt"
    path.parent.mkdir()
    if kind == "random bytes":
        path.write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    elif kind == "pickle with code":
        path.write_bytes(pickle.dumps({"model": _Exploit(marker)}, protocol=2))
    elif kind == "torch.save with code":
        torch.save({"model": _Exploit(marker), "epoch": 1}, path)
    elif kind == "empty":
        path.write_bytes(b"")
    else:
        buffer = io.BytesIO()
        torch.save({"model": SegNet(6, width=0.125).state_dict()}, buffer)
        path.write_bytes(buffer.getvalue()[: len(buffer.getvalue()) // 2])
    assert not marker.exists()
    with pytest.raises(DataError, match=rf"{re.escape(str(path))}: not a PyTorch checkpoint") as caught:
        read_checkpoint(path)
    assert "\n" not in str(caught.value)
    assert not marker.exists(), "loading the checkpoint ran code"


def test_a_training_checkpoint_that_would_run_code_stops_the_resume(tmp_path):
    from src.train.checkpoint import resume

    marker, path = tmp_path / "pwned", tmp_path / "last.pt"
    torch.save({"model": _Exploit(marker), "epoch": 1, "fingerprint": "x"}, path)
    model = SegNet(6, width=0.125)
    with pytest.raises(DataError, match="last.pt: not a PyTorch checkpoint"):
        resume(path, model, torch.optim.SGD(model.parameters(), lr=0.1), "x")
    assert not marker.exists()


# --- datasets ----------------------------------------------------------------------------------

def test_terrain_roots_with_zero_usable_files_name_the_roots(raw_copy, tmp_path, build_terrain):
    for image in (raw_copy / "ade20k").rglob("*.jpg"):
        image.write_bytes(b"not a jpeg")
    for photo in (raw_copy / "opensurfaces" / "photos").iterdir():
        photo.write_bytes(b"not a jpeg")
    with pytest.raises(DataError, match="no usable images") as caught:
        build_terrain(raw_copy, tmp_path / "terrain")
    assert str(raw_copy / "ade20k") in str(caught.value) and str(raw_copy / "opensurfaces") in str(caught.value)
    assert ".tmp-" not in str(caught.value) and "\n" not in str(caught.value)


def test_geomat_root_with_zero_usable_files_names_the_root(raw_copy, smoke_settings, tmp_path):
    for patch in (raw_copy / "geomat").rglob("*.mat"):
        patch.write_bytes(b"\x00" * 10)
    with pytest.raises(DataError, match=rf"{re.escape(str(raw_copy / 'geomat'))}: no usable patches"):
        build_roughness_dataset(str(raw_copy / "geomat"), smoke_settings.roughness, tmp_path / "out")


def test_roughness_dataset_under_a_path_with_spaces_and_non_ascii_characters(raw_root, smoke_settings, tmp_path):
    """(build_terrain on such a path: test_datasets.test_paths_with_spaces_and_non_ascii_characters.)"""
    root = tmp_path / "dätä mit leer" / "gëomat ü"
    shutil.copytree(raw_root / "geomat", root)
    out = tmp_path / "äusgabe mit leer" / "roughness"
    stats = build_roughness_dataset(str(root), smoke_settings.roughness, out)
    plain = build_roughness_dataset(str(raw_root / "geomat"), smoke_settings.roughness, tmp_path / "plain")
    assert stats["skipped"]["total"] == 0 and stats["splits"] == plain["splits"]
    assert sorted(p.name for p in out.rglob("*.npz")) == sorted(p.name for p in (tmp_path / "plain").rglob("*.npz"))


# --- failing writes ----------------------------------------------------------------------------

def _raising_fdopen(*args, **kwargs):
    handle = open(*args, **kwargs)     # closed by the caller's `with`

    class Full:
        def __enter__(self):
            return self

        def __exit__(self, *exc):
            handle.close()

        def write(self, data):
            raise OSError(errno.ENOSPC, "No space left on device")

    return Full()


@pytest.mark.parametrize("fault", ["disk full", "read-only output folder"])
def test_a_failing_write_keeps_the_previous_output_and_is_one_line(fault, raw_root, smoke_params, tmp_path,
                                                                   monkeypatch, capsys):
    """build_roughness as `dvc repro` runs it, in a folder whose data/roughness holds a previous output."""
    import src.core.atomic
    from stages.build_roughness import build_roughness

    monkeypatch.chdir(tmp_path)
    params = {**smoke_params, "data": {**smoke_params["data"], "geomat_root": str(raw_root / "geomat")}}
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    previous = tmp_path / "data" / "roughness"
    (previous / "train").mkdir(parents=True)
    (previous / "stats.json").write_text('{"previous": true}\n')
    (previous / "train" / "a.npz").write_bytes(b"previous patch")
    if fault == "disk full":
        monkeypatch.setattr(src.core.atomic.os, "fdopen", lambda fd, mode: _raising_fdopen(fd, mode))
    else:
        def read_only(*args, **kwargs):
            raise OSError(errno.EROFS, "Read-only file system", kwargs.get("dir"))
        monkeypatch.setattr(src.core.atomic.tempfile, "mkdtemp", read_only)
    with pytest.raises(SystemExit) as stop:
        run_stage("build_roughness", build_roughness)
    assert stop.value.code == 1
    line = _one_line(capsys.readouterr().err)
    if fault == "disk full":
        assert line == "error: build_roughness: data/roughness/stats.json: No space left on device"
    else:
        assert line == "error: build_roughness: data: Read-only file system"
    assert sorted(p.relative_to(tmp_path / "data").as_posix() for p in (tmp_path / "data").rglob("*")) == [
        "roughness", "roughness/stats.json", "roughness/train", "roughness/train/a.npz"]
    assert (previous / "stats.json").read_text() == '{"previous": true}\n'


def test_write_json_that_fails_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    import src.core.atomic

    target = tmp_path / "metrics.json"
    target.write_text("old\n")
    monkeypatch.setattr(src.core.atomic.os, "fdopen", lambda fd, mode: _raising_fdopen(fd, mode))
    with pytest.raises(OSError, match="No space left") as caught:
        src.core.atomic.write_json(target, {"new": 1})
    assert caught.value.filename == str(target)
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"] and target.read_text() == "old\n"


# --- nothing the pipeline reads can run code ---------------------------------------------------

# (pattern, what it is); a match is allowed only where the code is reviewed and listed in ALLOWED.
FORBIDDEN = [
    (r"\bpickle\.loads?\(", "pickle.load: runs code in the file"),
    (r"Unpickler\(", "an Unpickler (or a subclass)"),
    (r"(?<![\w.])(eval|exec)\(", "eval/exec"),
    (r"shell\s*=\s*True", "a shell command line"),
    (r"\bos\.(system|popen)\(", "os.system/os.popen"),
    (r"allow_pickle\s*=\s*True", "np.load with pickles"),
    (r"\byaml\.(load|unsafe_load|full_load)\(", "yaml.load without safe_load"),
    (r"\bmarshal\.loads?\(", "marshal.load"),
]
# The one reviewed exception: ADE20K's index_ade20k.pkl, read by an Unpickler whose find_class
# admits NumPy arrays and plain containers only (src/data/ade20k.py, tested in test_formats.py).
ALLOWED = {("src/data/ade20k.py", "class _ArraysOnlyUnpickler(pickle.Unpickler):"),
           ("src/data/ade20k.py", "_ArraysOnlyUnpickler(handle).load()")}


def _python_files():
    for folder in ("src", "stages", "benchmarks"):
        yield from sorted((REPOSITORY / folder).rglob("*.py"))


def _findings(name: str, text: str) -> list[str]:
    found = []
    for number, line in enumerate(text.splitlines(), 1):
        code = line.split("#", 1)[0]
        if any(name == file and snippet in code for file, snippet in ALLOWED):
            continue
        found += [f"{name}:{number}: {what}: {line.strip()}" for pattern, what in FORBIDDEN if re.search(pattern, code)]
    # torch.load anywhere: every call must pass weights_only=True
    for node in ast.walk(ast.parse(text)):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "load"
                and isinstance(node.func.value, ast.Name) and node.func.value.id == "torch"
                and not any(k.arg == "weights_only" and isinstance(k.value, ast.Constant) and k.value.value is True
                            for k in node.keywords)):
            found.append(f"{name}:{node.lineno}: torch.load without weights_only=True")
    return found


def test_no_code_reads_a_file_in_a_way_that_can_run_code():
    found = [finding for path in _python_files()
             for finding in _findings(path.relative_to(REPOSITORY).as_posix(), path.read_text(encoding="utf-8"))]
    assert not found, "\n".join(found)


def test_the_scan_finds_what_it_looks_for():
    samples = ["pickle.load(handle)", "pickle.loads(data)", "eval(text)", "exec(code)",
               "subprocess.run(cmd, shell=True)", "os.system('ls')", "np.load(p, allow_pickle=True)",
               "yaml.load(text)", "torch.load(path)", "torch.load(path, weights_only=False)",
               "torch.load(\n    Path(path),\n    map_location='cpu')", "_ArraysOnlyUnpickler(handle).load()"]
    for sample in samples:
        assert _findings("src/x.py", sample), sample
    for fine in ["model.eval()", "torch.load(Path(p), map_location='cpu', weights_only=True)", "yaml.safe_load(t)",
                 "np.load(p, allow_pickle=False)", "subprocess.run(['ls'], check=True)"]:
        assert not _findings("src/x.py", fine), fine
    assert not _findings("src/data/ade20k.py", "index = _ArraysOnlyUnpickler(handle).load()")


def test_ade20k_unpickler_is_the_restricted_one():
    from src.data import ade20k

    assert ade20k._ArraysOnlyUnpickler.find_class is not pickle.Unpickler.find_class
    allowed = ade20k._ArraysOnlyUnpickler._ALLOWED
    assert all(module.startswith(("numpy", "collections", "_codecs")) for module, _ in allowed)
    assert ("builtins", "open") not in allowed and ("os", "system") not in allowed
