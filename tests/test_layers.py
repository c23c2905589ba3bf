"""Imports point down the layers of docs/architecture.md: each package of src/ imports only the ones
below it (read from every import statement, inside functions too)."""

from __future__ import annotations

import pytest

from src.train.code_hash import imported_files
from tests.helpers import REPOSITORY

SRC = REPOSITORY / "src"
# package (or module) -> what it may import besides itself and src/__init__.py
ALLOWED = {
    "core": set(),
    "statistics": set(),
    "colours": {"core"},
    "sizes": set(),
    "data": {"core"},
    "models": {"core", "caffe_import"},            # caffe_import: only src/models/caffe/, its public door
    "caffe_import": {"core", "models"},
    "evaluation": {"core", "data", "models"},
    "deploy": {"core", "models", "sizes"},
    "train": {"core", "data", "models", "evaluation", "statistics", "params"},
    "robot": {"core", "data", "models", "evaluation"},
    "report": {"core", "robot", "statistics", "colours", "sizes"},   # the report reads what stages wrote, never a model
    "inference": {"core", "data", "models", "evaluation", "deploy", "robot", "sizes", "colours", "params"},
    "params": {"core"},
    "sweep": {"train"},
    "metrics": {"evaluation"},
}


def layer(path) -> str:
    return path.relative_to(SRC).parts[0].removesuffix(".py")


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_each_package_imports_only_the_layers_below_it(package):
    files = sorted((SRC / package).rglob("*.py")) if (SRC / package).is_dir() else [SRC / f"{package}.py"]
    wrong = sorted({(file.relative_to(REPOSITORY).as_posix(), layer(target))
                    for file in files for target in imported_files(file.resolve())
                    if target != SRC / "__init__.py" and layer(target) not in ALLOWED[package] | {package}})
    assert not wrong, f"{package} imports above its layer: {wrong}"


def test_every_package_has_a_layer():
    found = {layer(path) for path in SRC.rglob("*.py") if path != SRC / "__init__.py"}
    assert found == set(ALLOWED)
