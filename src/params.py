"""The composed configuration: `conf/` (Hydra) -> `params.yaml` (what `dvc repro` reads).

`python -m src.params [override ...]` rewrites params.yaml exactly as DVC's Hydra composition
(`dvc exp run -S ...`) does: compose, resolve interpolations, dump with OmegaConf."""

from __future__ import annotations

import sys
from pathlib import Path

import yaml
from hydra import compose, initialize_config_dir
from hydra.errors import HydraException
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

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


def _one_line(error: Exception) -> str:
    """Hydra's message on one line: its first line, and the options it lists for a missing group option."""
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    if not lines:
        return type(error).__name__
    options = []
    if len(lines) > 1 and lines[1].startswith("Available options"):
        options = [line for line in lines[2:] if not line.startswith(("Config search path", "provider="))]
    hint = [line for line in lines[1:2] if line.startswith("To append")]
    key = getattr(error, "full_key", None)       # OmegaConf: the key whose value failed
    if key and key not in lines[0]:
        lines[0] = f"{key}: {lines[0]}"
    return " ".join([lines[0], *hint, *([f"(available: {', '.join(options)})"] if options else [])])


def _number(params: dict, dotted_key: str):
    value = params
    for part in dotted_key.split("."):
        if not isinstance(value, dict) or part not in value:
            return None
        value = value[part]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(dotted_key, f"{value!r} must be a number")
    return value


def check_ranges(params: dict) -> dict:
    """The values whose range a stage would otherwise find late (or never): learning rates > 0,
    inference.confidence_threshold within 0..1, roughness.neighbours >= 3. Absent keys are not checked."""
    rates = ["segmentation_training.learning_rate",
             *(f"optimizers.{name}.learning_rate" for name in (params.get("optimizers") or {}))]
    for key in rates:
        value = _number(params, key)
        if value is not None and not value > 0:
            raise ConfigError(key, f"{value} must be positive")
    value = _number(params, "inference.confidence_threshold")
    if value is not None and not 0.0 <= value <= 1.0:
        raise ConfigError("inference.confidence_threshold", f"{value} must be within 0..1")
    value = _number(params, "roughness.neighbours")
    if value is not None and not (value >= 3 and float(value).is_integer()):
        raise ConfigError("roughness.neighbours", f"{value}: a plane fit needs a whole number >= 3")
    return params


def load_params(path: str | Path = "params.yaml") -> dict:
    """params.yaml as plain dicts and lists, its ranges checked (check_ranges: every stage reads it here)."""
    path = Path(path)
    try:
        params = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as error:
        raise ConfigError(str(path), f"cannot read the parameters ({error})") from error
    if not isinstance(params, dict):
        raise ConfigError(str(path), "the parameters file is not a mapping")
    return check_ranges(params)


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
    """Compose and write params.yaml; an unknown key or group option, or a value out of range, is one
    line on stderr (exit 1) and params.yaml is left as it was."""
    try:
        text = compose_params(argv)
        check_ranges(yaml.safe_load(text))
    except (HydraException, OmegaConfBaseException) as error:
        print(f"error: params: {_one_line(error)}", file=sys.stderr)
        raise SystemExit(1) from None
    except ConfigError as error:
        print(f"error: params: {error}", file=sys.stderr)
        raise SystemExit(1) from None
    write_text(PARAMS_FILE, text)
    print(f"wrote {PARAMS_FILE.relative_to(REPOSITORY)} from conf/ {' '.join(argv)}".rstrip())


if __name__ == "__main__":
    main(sys.argv[1:])
