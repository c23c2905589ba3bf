"""Training (Sec. III, App. B.1.3, B.2.3): one-epoch smoke runs, overfitting a fixed batch, bitwise determinism, and
a run killed mid-way that resumes to the same weights as an uninterrupted one."""

from __future__ import annotations

import copy
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from src.data.datasets import RoughnessDataset, TerrainSegmentationDataset
from src.models import build_model
from src.models.segnet import SegNet
from src.models.terrain_model import TerrainModel
from src.train.checkpoint import read_checkpoint, save_weights
from src.train.losses import euclidean
from tests.helpers import train_roughness, train_segmentation

REPOSITORY = Path(__file__).resolve().parents[2]


def _params(smoke_params: dict, **training) -> dict:
    params = copy.deepcopy(smoke_params)
    params["segmentation_training"].update(training)
    return params


def _equal_states(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize("network", ["segnet", "enet"])
def test_one_epoch_smoke_train(smoke_data, smoke_params, tmp_path, network):
    model, history = train_segmentation(network, _params(smoke_params, epochs=1), smoke_data / "terrain",
                                        tmp_path / "last.pt")
    assert len(history) == 1 and 0.0 <= history[0]["val_mean_iou"] <= 1.0
    assert history[0]["train_loss"] > 0 and read_checkpoint(tmp_path / "last.pt")["epoch"] == 1


def test_roughness_training_reads_frozen_segmentation_weights(smoke_data, smoke_params, tmp_path):
    params = copy.deepcopy(smoke_params)
    params["roughness_training"]["epochs"] = 1
    segmentation = build_model("segnet", 6, **params["models"]["segnet"])
    save_weights(tmp_path / "segnet.pt", segmentation)
    model, history, baseline = train_roughness("sgd", "berhu", params, smoke_data / "roughness", tmp_path / "segnet.pt",
                                               tmp_path / "last.pt")
    assert _equal_states(model.segmentation.state_dict(), segmentation.state_dict())   # frozen: unchanged
    assert history[0]["val_rmse"] > 0 and baseline["val_rmse"] > 0


def test_from_scratch_the_layers_under_the_tap_learn_with_the_branch_and_no_weights_are_read(smoke_data, smoke_params,
                                                                                             tmp_path):
    from src.core.config import as_params
    from src.models.trained import build_segmentation_network

    params = copy.deepcopy(smoke_params)
    params["roughness_training"].update(epochs=1, features="scratch")
    torch.manual_seed(params["seed"])                 # the random start the training draws
    untrained = build_segmentation_network("segnet", as_params(params).models)
    weights = tmp_path / "segnet.pt"
    save_weights(weights, build_model("segnet", 6, **params["models"]["segnet"]))   # must not be loaded
    model, history, _ = train_roughness("sgd", "berhu", params, smoke_data / "roughness", weights,
                                        tmp_path / "last.pt")
    after, before = model.segmentation.state_dict(), untrained.state_dict()
    tap = {name for name in after if name.startswith(("encoder.0.", "encoder.1."))}
    convolutions = [name for name in tap if after[name].ndim == 4]     # a BN scale's step can round away at 1.0
    assert convolutions and all(not torch.equal(after[name], before[name]) for name in convolutions)
    assert all(torch.equal(after[name], before[name]) for name in after if name not in tap)   # never ran
    assert 0 <= history[0]["val_range_ratio"] < 10


def test_segmentation_loss_decreases_on_a_fixed_batch(smoke_data):
    torch.manual_seed(0)
    images, labels = next(iter(torch.utils.data.DataLoader(TerrainSegmentationDataset(smoke_data / "terrain", "train"),
                                                           batch_size=4)))
    model = SegNet(6, width=0.125)
    optimizer = torch.optim.SGD(model.parameters(), lr=0.05, momentum=0.9)
    criterion = torch.nn.CrossEntropyLoss(ignore_index=6)
    losses = []
    for _ in range(40):
        optimizer.zero_grad()
        loss = criterion(model(images), labels)
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert losses[-1] < 0.5 * losses[0]


def test_roughness_branch_loss_decreases_on_a_fixed_batch(smoke_data):
    torch.manual_seed(0)
    train_split = RoughnessDataset(smoke_data / "roughness", "train")
    images, roughness, valid = next(iter(torch.utils.data.DataLoader(train_split,
                                                                     batch_size=8)))
    model = TerrainModel(SegNet(6, width=0.125))
    model.freeze_segmentation()
    model.roughness.start_from_constant(float(roughness[valid].mean()))
    optimizer = torch.optim.Adam(model.roughness.parameters(), lr=3e-3)
    with torch.no_grad():
        tap = model.segmentation.tap(images)
    losses = []
    for _ in range(150):
        optimizer.zero_grad()
        loss = euclidean(model.roughness(tap), roughness, valid)
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert losses[-1] < 0.8 * losses[0]          # the first loss is the predict-the-mean one


def test_same_seed_same_params_give_bitwise_identical_weights_and_metrics(smoke_data, smoke_params, tmp_path):
    params = _params(smoke_params, epochs=2)
    runs = [train_segmentation("enet", params, smoke_data / "terrain", tmp_path / f"{i}.pt")
            for i in (0, 1)]
    assert _equal_states(runs[0][0].state_dict(), runs[1][0].state_dict())
    assert runs[0][1] == runs[1][1]              # the history holds no wall-clock time
    other = _params(smoke_params, epochs=2)
    other["seed"] = 1
    third, _ = train_segmentation("enet", other, smoke_data / "terrain", tmp_path / "seed1.pt")
    assert not _equal_states(third.state_dict(), runs[0][0].state_dict())


RUNNER = """
import sys, yaml, torch
from pathlib import Path
from tests.helpers import train_segmentation
params = yaml.safe_load(Path(sys.argv[1]).read_text())
model, history = train_segmentation("segnet", params, Path(sys.argv[2]), Path(sys.argv[3]))
torch.save(model.state_dict(), sys.argv[4])
"""


@pytest.mark.slow
def test_killed_run_resumes_to_the_same_weights(smoke_data, smoke_params, tmp_path):
    import yaml

    params = _params(smoke_params, epochs=4)
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    environment = {**os.environ, "PYTHONPATH": str(REPOSITORY)}

    def command(checkpoint: str, out: str) -> list[str]:
        return [sys.executable, "-c", RUNNER, str(tmp_path / "params.yaml"), str(smoke_data / "terrain"),
                str(tmp_path / checkpoint), str(tmp_path / out)]

    subprocess.run(command("straight.pt", "straight_final.pt"), env=environment, check=True)
    victim = subprocess.Popen(command("killed.pt", "killed_final.pt"), env=environment)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (tmp_path / "killed.pt").exists():
        time.sleep(0.05)
    victim.send_signal(signal.SIGKILL)
    victim.wait()
    done = read_checkpoint(tmp_path / "killed.pt")["epoch"]
    assert 1 <= done < 4, "the run was meant to die mid-way"
    subprocess.run(command("killed.pt", "killed_final.pt"), env=environment, check=True)
    straight = torch.load(tmp_path / "straight_final.pt", weights_only=True)
    resumed = torch.load(tmp_path / "killed_final.pt", weights_only=True)
    assert _equal_states(straight, resumed)


def test_a_checkpoint_of_other_settings_or_code_is_not_resumed(tmp_path, monkeypatch):
    from src.train import checkpoint as checkpoints

    model = SegNet(6, width=0.125)
    optimizer = torch.optim.SGD(model.parameters(), lr=0.1)
    run = checkpoints.fingerprint({"lr": 0.1})
    checkpoints.save_checkpoint(tmp_path / "last.pt", model, optimizer, 3, [{"epoch": 3}], run, model.state_dict())
    assert checkpoints.resume(tmp_path / "last.pt", model, optimizer, run)[0] == 3
    other = checkpoints.fingerprint({"lr": 0.2})
    assert checkpoints.resume(tmp_path / "last.pt", model, optimizer, other)[:2] == (0, [])
    threads = torch.get_num_threads()
    try:                                       # another thread count sums in another order: another run
        torch.set_num_threads(threads + 1)
        assert checkpoints.fingerprint({"lr": 0.1}) != run
    finally:
        torch.set_num_threads(threads)
    monkeypatch.setattr(checkpoints, "source_hash", lambda: "other code")
    assert checkpoints.fingerprint({"lr": 0.1}) != run


def test_the_code_hash_covers_every_module_a_training_imports():
    """What a training process has loaded once its modules are imported is in the hashed files."""
    from src.train import code_hash

    script = ("import sys, json; import src.train.jobs, src.train.pretraining; "
              "print(json.dumps([m.__file__ for k, m in sys.modules.items() if k.split('.')[0] == 'src']))")
    loaded = json.loads(subprocess.run([sys.executable, "-c", script], cwd=REPOSITORY, capture_output=True,
                                       text=True, check=True).stdout)
    hashed = {path.resolve() for path in code_hash.training_sources()}
    checked_only = {(REPOSITORY / name).resolve() for name in code_hash.CHECKED_NOT_READ}
    missing = sorted(str(path) for path in map(Path, loaded) if Path(path).resolve() not in hashed | checked_only)
    assert not missing, f"training imports code the fingerprint does not hash: {missing}"


def test_the_code_hash_follows_imports_inside_functions_and_leaves_out_what_training_never_runs(tmp_path):
    from src.train import code_hash

    hashed = {path.relative_to(REPOSITORY).as_posix() for path in code_hash.training_sources()}
    assert "src/data/source_tasks.py" in hashed          # the pretraining's source task
    never_run = ("src/caffe_import/", "src/deploy/", "src/report/", "src/robot/", "src/inference/", "src/train/sweep",
                 "src/core/stage.py", "benchmarks/", "stages/")
    assert not [path for path in hashed if path.startswith(never_run)]
    module = tmp_path / "module.py"
    module.write_text("def f():\n    from src.core import paths\n    import src.models.enet\n")
    assert code_hash.imported_files(module) == {REPOSITORY / name for name in (
        "src/__init__.py", "src/core/__init__.py", "src/core/paths.py", "src/models/__init__.py", "src/models/enet.py")}


def test_no_training_code_reads_the_settings_the_fingerprint_leaves_out():
    """src/core/config/robot.py is imported (params.yaml is checked whole) but only for the robot sections:
    the hashed code names it in two imports and reads `robot` and `traverse` only to check them."""
    from src.train import code_hash

    use = re.compile(r"""\.(robot|traverse)\b|\[["'](robot|traverse)["']\]|src\.core\.config\.robot""")
    found = {(path.relative_to(REPOSITORY / "src").as_posix(), line.strip())
             for path in code_hash.training_sources() for line in path.read_text().splitlines() if use.search(line)}
    assert found == {("core/config/schema.py", "from src.core.config.robot import DriveSettings, PolicySettings"),
                     ("core/config/schema.py", "self.traverse.check_against(self.robot)"),
                     ("core/outputs.py", "from src.core.config.robot import STATES, TERRAINS")}


def test_pretrained_file_that_is_not_a_checkpoint_is_a_one_line_data_error(smoke_params, tmp_path):
    from src.core.config import as_params
    from src.core.errors import DataError
    from src.models.trained import build_segmentation_network

    junk = tmp_path / "cityscapes.caffemodel.pt"
    junk.write_bytes(b"\x80\x04 definitely not weights")
    training = {**smoke_params["segmentation_training"], "pretrained": {"segnet": str(junk)}}
    params = as_params({**smoke_params, "segmentation_training": training})
    with pytest.raises(DataError, match="cityscapes.caffemodel.pt: segmentation_training.pretrained.segnet: "
                                        "not a PyTorch checkpoint"):
        build_segmentation_network("segnet", params.models, params.segmentation_training.pretrained_for("segnet"))


@pytest.mark.parametrize(("made_for", "given_to"), [("segnet", "enet"), ("enet", "segnet")])
def test_a_weights_file_of_the_other_network_is_one_line_naming_the_key(smoke_params, tmp_path, made_for, given_to):
    from src.core.config import as_params
    from src.core.errors import DataError
    from src.models.trained import build_segmentation_network
    from src.models.weights import save_weights

    params = as_params(smoke_params)
    path = tmp_path / f"{made_for}.pt"
    save_weights(path, build_segmentation_network(made_for, params.models), network=made_for)
    with pytest.raises(DataError, match=f"{made_for}.pt: segmentation_training.pretrained.{given_to}: ") as raised:
        build_segmentation_network(given_to, params.models, str(path))
    assert "\n" not in str(raised.value)


def test_each_network_starts_from_its_own_file_and_the_other_stays_from_scratch(smoke_params):
    from src.core.config import as_params

    training = {**smoke_params["segmentation_training"], "pretrained": {"enet": "weights/enet.pt"}}
    settings = as_params({**smoke_params, "segmentation_training": training}).segmentation_training
    assert settings.pretrained_for("enet") == "weights/enet.pt" and settings.pretrained_for("segnet") is None


def test_an_optimizer_is_built_from_its_checked_settings(smoke_params):
    from src.core.config import as_params, as_settings
    from src.core.config.training import AdamSettings, RMSpropSettings, SGDSettings
    from src.core.errors import ConfigError
    from src.train.optimizers import build_optimizer

    parameters = [torch.nn.Parameter(torch.zeros(2))]
    sgd = build_optimizer(parameters, SGDSettings(0.01, momentum=0.9, weight_decay=5e-4))
    assert isinstance(sgd, torch.optim.SGD)
    assert (sgd.defaults["lr"], sgd.defaults["momentum"], sgd.defaults["weight_decay"]) == (0.01, 0.9, 5e-4)
    adam = build_optimizer(parameters, as_settings(AdamSettings, {"learning_rate": 1e-3}, "optimizers.adam"))
    assert isinstance(adam, torch.optim.Adam) and adam.defaults["lr"] == 1e-3
    rmsprop = build_optimizer(parameters, RMSpropSettings(1e-3, alpha=0.9))
    assert isinstance(rmsprop, torch.optim.RMSprop) and rmsprop.defaults["alpha"] == 0.9
    with pytest.raises(ConfigError, match="config key optimizers.rmsprop.learning_rate: is not set"):
        as_settings(RMSpropSettings, {"momentum": 0.5}, "optimizers.rmsprop")
    with pytest.raises(ConfigError, match="config key optimizers.adam.momentum: unknown key"):
        as_settings(AdamSettings, {"learning_rate": 1e-3, "momentum": 0.5}, "optimizers.adam")
    with pytest.raises(ConfigError, match="config key optimizer: 'lbfgs' must be one of sgd, adam, rmsprop"):
        as_params({**smoke_params, "optimizer": "lbfgs"})
