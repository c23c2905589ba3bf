"""The committed run beside this one: reports/reference.json written by `python -m src.report.reference`
(read back in its schema, --check), and the report's section "This run against the committed one":
a data folder identical or not, a metric identical, within or outside the seed spread, or with no
spread measured, and one sentence when no run is committed. Fixture inputs in tmp_path."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import yaml

from src.core import outputs
from src.core.config import as_params
from src.core.errors import DataError
from src.report import hand_run_files, reference
from src.report.inputs import REFERENCE, load_inputs, tree_digest
from tests.helpers import tree_digest as helpers_tree_digest
from tests.report.test_report import parse, render, write_report_inputs

NETWORKS_STD = 0.01                      # the fixture's networks experiment: 3 seeds 0.01 apart
GRID_STD = math.sqrt(0.5 * 0.01 ** 2)    # roughness_grid: 2 seeds 0.01 apart


def write_data_folders(root: Path) -> None:
    """Small data stage outputs beside the fixture's data/terrain/stats.json."""
    (root / "data/raw/ade20k").mkdir(parents=True, exist_ok=True)
    (root / "data/raw/ade20k/a.jpg").write_bytes(b"\xff\xd8 an image")
    (root / "data/raw/b.txt").write_text("b\n")
    (root / "data/camera/images").mkdir(parents=True, exist_ok=True)
    (root / "data/camera/images/c_0001.jpg").write_bytes(b"\xff\xd8 a photo")
    (root / "data/roughness/train").mkdir(parents=True, exist_ok=True)
    (root / "data/roughness/train/p_0001.npz").write_bytes(b"PK patch")


@pytest.fixture
def workspace(tmp_path) -> Path:
    """A run's outputs, its data folders and its committed reference (written from it by the CLI)."""
    root = tmp_path / "repo"
    write_report_inputs(root)
    write_data_folders(root)
    reference.main(["--root", str(root)])
    return root


def inputs_of(root: Path):
    params = yaml.safe_load((root / "params.yaml").read_text(encoding="utf-8"))
    return load_inputs(root, as_params(params), root / "params.yaml")


def section(root: Path) -> dict[str, list[str]]:
    """The section's rows by their first cell: the other cells' texts."""
    table = reference.reference_table(inputs_of(root))
    return {row[0].text: [cell.text for cell in row[1:]] for row in table.rows}


def edit_reference(root: Path, edit) -> None:
    path = root / REFERENCE
    payload = json.loads(path.read_text(encoding="utf-8"))
    edit(payload)
    outputs.write_output(path, hand_run_files.RunReference, payload)


# ------------------------------------------------------------------------------------------- verdicts

@pytest.mark.parametrize(("this", "committed", "spread", "expected"), [
    (0.25, 0.25, 0.01, "identical"),
    (0.25, 0.25, None, "identical"),
    (None, None, None, "identical"),                    # both undefined (a class absent from both)
    (0.25, 0.25 + 1e-12, 0.01, "within the seed spread"),
    (0.5, 0.625, 0.0625, "within the seed spread"),     # exactly 2 x std (binary fractions: exact)
    (0.25, 0.2701, 0.01, "outside the seed spread"),
    (0.25, 0.25 + 1e-12, None, "differs; no seed spread measured"),
    (0.25, None, 0.01, "differs"),
    (0.25, 0.2500001, 0.0, "outside the seed spread"),  # a spread of 0: only identical passes
])
def test_a_metric_is_identical_or_judged_by_twice_the_std_over_the_seeds(this, committed, spread, expected):
    assert reference.verdict(this, committed, spread) == expected


def test_the_tree_digest_is_the_one_the_tests_use(tmp_path):
    write_data_folders(tmp_path)
    assert tree_digest(tmp_path / "data/raw") == helpers_tree_digest(tmp_path / "data/raw")
    assert tree_digest(tmp_path / "data/nothing") is None


def test_an_identical_run_is_identical_in_every_row(workspace):
    table = reference.reference_table(inputs_of(workspace))
    verdicts = [row[-1].text for row in table.rows]
    assert set(verdicts) == {"identical"}
    assert len(verdicts) == 4 + 2 * 2 + 6 * 2 + 1 + len(reference.TRAVERSE_KEYS)
    assert all(row[-1].role == "verdict identical" for row in table.rows)
    assert table.notes[0] == f"{len(verdicts)} headline values: {len(verdicts)} identical."
    rows = {row[0].text: row for row in table.rows}
    segnet = rows["segnet: val mean IoU"]
    assert segnet[1].source == "metrics/segmentation.json#models.segnet.without_threshold.mean_iou"
    assert segnet[2].source == "reports/reference.json#segmentation.segnet.mean_iou"
    assert segnet[1].text == segnet[2].text and segnet[3].text == "0"
    assert segnet[4].text == "0.0100 (experiment networks, 3 seeds, reduced size)"
    assert "segmentation_training.epochs=4" in segnet[4].note                  # the experiment's sizes
    raw = rows["data/raw/ (tree digest)"]
    assert raw[1].note == f"sha256 {helpers_tree_digest(workspace / 'data/raw')}"


def test_each_verdict_of_the_section(workspace):
    inputs = inputs_of(workspace)
    segnet = inputs.segmentation["models"]["segnet"]["without_threshold"]
    enet = inputs.segmentation["models"]["enet"]["without_threshold"]
    rmse = inputs.roughness["models"]["sgd-berhu"]["rmse"]

    def edit(payload):
        payload["segmentation"]["enet"]["mean_iou"] = enet["mean_iou"] + 0.5 * NETWORKS_STD
        payload["segmentation"]["segnet"]["class_average_accuracy"] = (segnet["class_average_accuracy"]
                                                                      - 3 * NETWORKS_STD)
        payload["roughness"]["models"]["sgd-berhu"]["rmse"] = rmse + 1e-9
        payload["roughness"]["models"]["sgd-berhu"]["rmsle"] += 1e-9
        payload["roughness"]["baseline_rmse"] += 0.001
        payload["traverse"]["toggles"] += 2
        payload["data"]["data/terrain"] = "0" * 64
        del payload["roughness"]["models"]["adam-berhu"]
        payload["segmentation"]["fcn8s"] = {"mean_iou": 0.2, "class_average_accuracy": 0.3}

    edit_reference(workspace, edit)
    (workspace / "data/roughness/train/p_0001.npz").unlink()
    (workspace / "data/roughness/train").rmdir()
    (workspace / "data/roughness").rmdir()
    rows = section(workspace)
    assert rows["data/raw/ (tree digest)"][-1] == "identical"
    assert rows["data/terrain/ (tree digest)"][-1] == "differs"
    assert rows["data/roughness/ (tree digest)"][0] == "missing"
    assert rows["data/roughness/ (tree digest)"][-1] == "not in this run"
    assert rows["segnet: val mean IoU"][-1] == "identical"
    assert rows["enet: val mean IoU"][-1] == "within the seed spread"
    assert rows["enet: val mean IoU"][2] == "-0.0050"
    assert rows["segnet: val class-average accuracy"][-1] == "outside the seed spread"
    assert rows["segnet: val class-average accuracy"][2] == "+0.0300"
    assert rows["sgd-berhu: val RMSE (cm)"][-1] == "within the seed spread"
    assert rows["sgd-berhu: val RMSE (cm)"][2] == "-1.0e-09"                     # a last-bits difference shows
    assert rows["sgd-berhu: val RMSE (cm)"][3].startswith(f"{GRID_STD:.4f} (experiment roughness_grid, 2 seeds")
    # the fixture's roughness_grid measured no RMSLE: no spread for it
    assert rows["sgd-berhu: val RMSLE"][3] == "no seed spread measured"
    assert rows["sgd-berhu: val RMSLE"][-1] == "differs; no seed spread measured"
    assert rows["mean baseline: val RMSE (cm)"][-1] == "differs; no seed spread measured"
    assert rows["default drive: state toggles"][-1] == "differs; no seed spread measured"
    assert rows["default drive: state toggles"][2] == "-2"                            # this run − the committed one
    assert rows["adam-berhu: val RMSE (cm)"][1] == "—"
    assert rows["adam-berhu: val RMSE (cm)"][-1] == "not in the committed run"
    assert rows["fcn8s: val mean IoU"][0] == "—" and rows["fcn8s: val mean IoU"][-1] == "not in this run"


def test_a_setting_no_experiment_measured_has_no_spread(workspace):
    inputs = inputs_of(workspace)
    assert reference.seed_spread(inputs, "networks", {"model": "fcn8s"}, "val_mean_iou") is None
    assert reference.seed_spread(inputs, "nothing", {"model": "segnet"}, "val_mean_iou") is None
    found = reference.seed_spread(inputs, "networks", {"model": "enet"}, "val_mean_iou")
    assert found.experiment == "networks" and found.seeds == 3 and found.std == pytest.approx(NETWORKS_STD)


def test_the_section_names_the_machines_the_rule_and_the_spreads_origin(workspace):
    edit_reference(workspace, lambda payload: payload["machine"].update(isa="SSE2", cpu="Old CPU (4 cores)"))
    notes = " ".join(reference.reference_table(inputs_of(workspace)).notes)
    assert "made on Old CPU (4 cores), SSE2, at commit unknown (outside git), profile smoke" in notes
    assert "Another ISA than the committed run's" in notes and "oneDNN picks its kernels by ISA" in notes
    assert "|this − committed| ≤ 2 × the standard deviation over the seeds" in notes
    assert "experiments' reduced-size trainings" in notes
    assert "segmentation from experiment networks (segmentation_training.epochs=4)" in notes
    assert "roughness from experiment roughness_grid" in notes
    assert "params.yaml differs" not in notes
    (workspace / "params.yaml").write_text((workspace / "params.yaml").read_text() + "# edited\n")
    assert "params.yaml differs from the committed run's" in " ".join(
        reference.reference_table(inputs_of(workspace)).notes)


def test_the_section_is_in_the_page_with_its_verdicts(workspace):
    html = render(workspace)
    rows = parse(html).tables["reference"]
    assert rows and all(row[-1]["class"] == "verdict identical" for row in rows)
    assert '<a href="#reference">This run against the committed one</a>' in html
    assert "reports/reference.json" in parse_inputs(html)


def parse_inputs(html: str) -> list[str]:
    start = html.index('<table class="inputs">')
    body = html[start:html.index("</table>", start)]
    return [cell.split("</code>")[0] for cell in body.split("<tr><td><code>")[1:]]


def test_without_a_committed_run_the_section_says_so_and_the_report_renders(tmp_path):
    write_report_inputs(tmp_path)
    html = render(tmp_path)
    assert parse(html).tables.get("reference", []) == []
    assert ("No committed run to compare with: reports/reference.json is missing (`python -m src.report.reference` "
            "writes it from the outputs of a finished `dvc repro`).") in html
    assert "reports/reference.json" not in parse_inputs(html)


def test_a_malformed_reference_is_one_line_naming_it(workspace):
    path = workspace / REFERENCE
    payload = json.loads(path.read_text())
    del payload["traverse"]["toggles"]
    path.write_text(json.dumps(payload))
    with pytest.raises(DataError) as raised:
        inputs_of(workspace)
    assert str(raised.value) == "reports/reference.json: no key 'traverse.toggles'"


# --------------------------------------------------------------------------------------------- writer

def test_the_writer_round_trips_the_workspace_run(workspace, capsys):
    written = outputs.read_output(workspace, REFERENCE, hand_run_files.RunReference)
    payloads = {name: json.loads((workspace / name).read_text()) for name in
                ("metrics/segmentation.json", "metrics/roughness.json", "metrics/traverse.json")}
    assert written["data"] == {folder: helpers_tree_digest(workspace / folder)
                               for folder in ("data/raw", "data/camera", "data/terrain", "data/roughness")}
    segmentation = payloads["metrics/segmentation.json"]["models"]
    assert written["segmentation"] == {network: {key: scores["without_threshold"][key]
                                                 for key in ("mean_iou", "class_average_accuracy")}
                                       for network, scores in segmentation.items()}
    roughness = payloads["metrics/roughness.json"]
    assert written["roughness"]["models"]["sgd-berhu"] == {key: roughness["models"]["sgd-berhu"][key]
                                                           for key in ("rmse", "rmsle")}
    assert written["roughness"]["baseline_rmse"] == roughness["baseline"]["rmse"]
    traverse = payloads["metrics/traverse.json"]["courses"]["default"]            # the first course
    assert written["traverse"]["wrong_state_frames"] == traverse["wrong_state_frames"] == 3
    assert written["traverse"]["wrong_state"] == traverse["wrong_state"]
    params = as_params(yaml.safe_load((workspace / "params.yaml").read_text()))
    assert written["source"]["profile"] == params.profile == "smoke"
    assert written["source"]["commit"] == "unknown" and written["source"]["dirty"] is None
    assert written["machine"]["isa"] and written["machine"]["cpu"].endswith("cores)")
    # written through src.core.atomic: stable JSON, nothing left beside it
    assert (workspace / REFERENCE).read_text().endswith("}\n")
    assert sorted(path.name for path in (workspace / "reports").iterdir() if path.name.startswith(".")) == []
    capsys.readouterr()
    reference.main(["--root", str(workspace), "--check"])
    assert "holds this workspace's data and metrics" in capsys.readouterr().out


def test_check_fails_naming_what_changed_and_writes_nothing(workspace, capsys):
    before = (workspace / REFERENCE).read_bytes()
    (workspace / "data/raw/b.txt").write_text("changed\n")
    with pytest.raises(SystemExit) as raised:
        reference.main(["--root", str(workspace), "--check"])
    assert raised.value.code == 1
    assert "differs from this workspace at data.data/raw" in capsys.readouterr().err
    assert (workspace / REFERENCE).read_bytes() == before


def test_the_writer_refuses_a_workspace_without_its_data_in_one_line(tmp_path, capsys):
    write_report_inputs(tmp_path)
    with pytest.raises(SystemExit) as raised:
        reference.main(["--root", str(tmp_path)])
    assert raised.value.code == 1
    error = capsys.readouterr().err.strip()
    assert error.startswith("error: reference: data/raw: missing") and "\n" not in error
    assert not (tmp_path / REFERENCE).exists()


@pytest.mark.parametrize(("flags", "isa"), [("fpu sse4_2 avx avx2 fma avx512f avx512bw avx512_vnni", "AVX-512"),
                                            ("fpu sse4_2 avx avx2 fma", "AVX2"),
                                            ("fpu sse4_2 avx avx2 avx512f amx_tile amx_int8", "AMX")])
def test_the_cpu_is_named_by_its_widest_vector_extension(flags, isa):
    found = reference.cpu_info(f"processor\t: 0\nmodel name\t: Test CPU 9000\nflags\t\t: {flags}\n\n"
                               f"processor\t: 1\nmodel name\t: Test CPU 9000\nflags\t\t: {flags}\n")
    assert found["isa"] == isa and found["cpu"].startswith("Test CPU 9000 (")
    assert "fpu" not in found["vector_flags"] and "avx2" in found["vector_flags"]
