"""The composed configuration: `conf/` (Hydra) -> `params.yaml` (what `dvc repro` reads).

`python -m src.params [override ...]` rewrites params.yaml exactly as DVC's Hydra composition
(`dvc exp run -S ...`) does: compose, resolve interpolations, dump with OmegaConf."""

from __future__ import annotations

import sys
from pathlib import Path

import yaml
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from src.atomic import write_text
from src.errors import ConfigError

REPOSITORY = Path(__file__).resolve().parents[1]
CONFIG_DIR = REPOSITORY / "conf"
PARAMS_FILE = REPOSITORY / "params.yaml"
MISSING = "???"


def compose_params(overrides: list[str] | None = None) -> str:
    """The YAML text of the configuration composed from conf/ with `overrides`."""
    with initialize_config_dir(str(CONFIG_DIR), version_base=None):
        config = compose(config_name="config", overrides=list(overrides or []))
    OmegaConf.resolve(config)
    return OmegaConf.to_yaml(config)


def load_params(path: str | Path = "params.yaml") -> dict:
    """params.yaml as plain dicts and lists."""
    path = Path(path)
    try:
        params = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as error:
        raise ConfigError(str(path), f"cannot read the parameters ({error})") from error
    if not isinstance(params, dict):
        raise ConfigError(str(path), "the parameters file is not a mapping")
    return params


def require(params: dict, dotted_key: str):
    """The value at `dotted_key` ("data.ade20k_root"); ConfigError if absent or left as ???."""
    value = params
    for part in dotted_key.split("."):
        if not isinstance(value, dict) or part not in value:
            raise ConfigError(dotted_key, "missing from params.yaml")
        value = value[part]
    if value == MISSING:
        raise ConfigError(dotted_key, "is not set (??? in conf/): pass it as an override, "
                                      f"e.g. python -m src.params {dotted_key}=/path")
    return value


def main(argv: list[str]) -> None:
    write_text(PARAMS_FILE, compose_params(argv))
    print(f"wrote {PARAMS_FILE.relative_to(REPOSITORY)} from conf/ {' '.join(argv)}".rstrip())


if __name__ == "__main__":
    main(sys.argv[1:])
