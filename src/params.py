"""The composed configuration: `conf/` (Hydra) -> `params.yaml` (what `dvc repro` reads).

`python -m src.params [override ...]` rewrites params.yaml exactly as DVC's Hydra composition
(`dvc exp run -S ...`) does: compose, resolve interpolations, dump with OmegaConf; then checks the
result against the schema (src/core/config), so a wrong type, unknown key or value out of range is
refused before params.yaml changes."""

from __future__ import annotations

import sys
from pathlib import Path

from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from src.core import paths
from src.core.atomic import write_text
from src.core.config import as_params
from src.core.errors import one_line_errors

REPOSITORY = Path(__file__).resolve().parents[1]
CONFIG_DIR = REPOSITORY / "conf"
REPOSITORY_PARAMS = REPOSITORY / paths.PARAMS          # the file this command writes, wherever it runs from
# Hydra is imported where it composes: the inference CLI and the benchmarks import this module for the
# paths above only.


def compose_params(overrides: list[str] | None = None) -> str:
    """The YAML text of the configuration composed from conf/ with `overrides`."""
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(str(CONFIG_DIR), version_base=None):
        config = compose(config_name="config", overrides=list(overrides or []))
    OmegaConf.resolve(config)
    return OmegaConf.to_yaml(config)


def hydra_problem(error: Exception) -> str:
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


def main(argv: list[str]) -> None:
    """Compose, check and write params.yaml; a problem is one line on stderr (exit 1) and params.yaml
    is left as it was."""
    from hydra.errors import HydraException

    try:
        text = compose_params(argv)
    except (HydraException, OmegaConfBaseException) as error:
        print(f"error: params: {hydra_problem(error)}", file=sys.stderr)
        raise SystemExit(1) from None
    with one_line_errors("params"):
        as_params(OmegaConf.create(text))
        write_text(REPOSITORY_PARAMS, text)
    print(f"wrote {REPOSITORY_PARAMS.name} from conf/ {' '.join(argv)}".rstrip())


if __name__ == "__main__":
    main(sys.argv[1:])
