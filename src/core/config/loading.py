"""Settings from a mapping, an OmegaConf DictConfig or params.yaml, checked against their schema.

The schema is a dataclass per config section (src/core/config/*.py): OmegaConf merges the values onto
it, so a wrong type, an unknown key or a value left as ??? fails with the key's path; the
dataclasses' `__post_init__` hold the range rules. Every failure is one ConfigError line."""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import TypeVar

import yaml
from omegaconf import DictConfig, ListConfig, OmegaConf
from omegaconf.errors import ConfigKeyError, MissingMandatoryValue, OmegaConfBaseException

from src.core.errors import ConfigError
from src.core.files import check_regular_file

Settings = TypeVar("Settings")


def joined(prefix: str, key: object) -> str:
    """`prefix.key`, or `prefix[0]` for a list index; either side may be empty."""
    key = "" if key is None else str(key)
    if not prefix or not key:
        return prefix or key
    return f"{prefix}{key}" if key.startswith("[") else f"{prefix}.{key}"


def problem(error: OmegaConfBaseException, key: str) -> str:
    """What OmegaConf found wrong, in the words this project's errors use."""
    if isinstance(error, MissingMandatoryValue):
        return f"is not set (missing, or ??? in conf/): set it, e.g. python -m src.params {key}=..."
    if isinstance(error, ConfigKeyError) and dataclasses.is_dataclass(error.object_type):
        known = ", ".join(field.name for field in dataclasses.fields(error.object_type))
        return f"unknown key (known: {known})"
    lines = [line for line in str(error.msg or error).splitlines() if line.strip()]
    return lines[0] if lines else type(error).__name__


def as_settings(schema: type[Settings], value: object, key: str = "") -> Settings:
    """`value` (a mapping, a DictConfig, or already a `schema`) as a checked `schema` instance;
    `key` is where the section sits in params.yaml (for the error messages)."""
    if isinstance(value, schema):
        return value
    if not isinstance(value, Mapping | DictConfig):
        raise ConfigError(key or schema.__name__, f"must be a mapping of settings, got {value!r}")
    try:
        node = OmegaConf.merge(OmegaConf.structured(schema), value)
    except OmegaConfBaseException as error:
        where = joined(key, full_path(str(error.full_key or ""), failing_key(schema, value)))
        raise ConfigError(where, problem(error, where)) from None
    try:
        return OmegaConf.to_object(node)
    except OmegaConfBaseException as error:
        where = joined(key, error.full_key)
        raise ConfigError(where, problem(error, where)) from None
    except ConfigError as error:           # a range rule of a section somewhere in the tree
        raise ConfigError(joined(joined(key, failing_section(node, error)), error.key), error.problem) from None


def full_path(reported: str, located: str) -> str:
    """The failing key's path from the root: OmegaConf reports it relative to the innermost node it
    was merging (in a list element, only the element's key or its index); `located` is the deepest
    key failing_key found failing on its own."""
    if reported.startswith(located):
        return reported                               # OmegaConf's own path reaches deeper
    if located == reported or located.endswith(f".{reported}") or located.endswith(f"[{reported}]"):
        return located
    return joined(located, f"[{reported}]" if reported.isdigit() else reported)


def failing_key(schema: type, value: object, path: str = "") -> str:
    """The deepest key of `value` (a mapping for the dataclass `schema`) whose value alone fails to
    merge onto the schema: the place of a merge error, into nested sections and list elements."""
    types = typing.get_type_hints(schema)
    for name, child in (value.items() if isinstance(value, Mapping | DictConfig) else ()):
        if name not in types:
            continue
        try:
            OmegaConf.merge(OmegaConf.structured(schema), {name: child})
        except OmegaConfBaseException:
            where, inner = joined(path, name), types[name]
            if dataclasses.is_dataclass(inner):
                return failing_key(inner, child, where)
            element = typing.get_args(inner)[-1] if typing.get_args(inner) else None
            if dataclasses.is_dataclass(element) and isinstance(child, list | ListConfig):
                return failing_element(element, child, where)
            if dataclasses.is_dataclass(element) and isinstance(child, Mapping | DictConfig):
                return failing_element(element, child, where, keyed=True)
            return where
    return path


def failing_element(schema: type, elements: object, path: str, keyed: bool = False) -> str:
    """failing_key for the first failing element of a list (or dict) of `schema` sections."""
    items = elements.items() if keyed else enumerate(elements)
    for name, element in items:
        try:
            OmegaConf.merge(OmegaConf.structured(schema), element)
        except OmegaConfBaseException:
            return failing_key(schema, element, joined(path, name if keyed else f"[{name}]"))
    return path


def failing_section(node: DictConfig, error: ConfigError, path: str = "") -> str:
    """The path of the innermost structured section under `node` whose range rule raises `error`
    (OmegaConf builds sections inner first, so the error does not say which one it came from)."""
    children = node.items_ex(resolve=False) if isinstance(node, DictConfig) else enumerate(node)
    for name, child in children:
        if not isinstance(child, DictConfig | ListConfig):
            continue
        where = joined(path, f"[{name}]" if isinstance(node, ListConfig) else name)
        if isinstance(child, DictConfig) and OmegaConf.get_type(child) not in (dict, None):
            try:
                OmegaConf.to_object(child)
            except ConfigError as raised:
                if str(raised) == str(error):
                    return failing_section(child, error, where)
        elif (found := failing_section(child, error, where)) != where:
            return found
    return path


def read_settings(schema: type[Settings], path: str | Path, key: str = "", section: bool = False) -> Settings:
    """A YAML file's settings as a checked `schema`: the whole file (params.yaml, or a file of one
    section), or with `section` only the part at `key` (params.yaml's `robot`)."""
    path = Path(path)
    if path.exists():
        check_regular_file(path)         # a named pipe would block OmegaConf.load forever
    try:
        values = OmegaConf.load(path)
    except (OSError, ValueError, yaml.YAMLError) as error:
        raise ConfigError(str(path), f"cannot read the settings ({' '.join(str(error).split())})") from error
    if not isinstance(values, DictConfig):
        raise ConfigError(str(path), "the settings file is not a mapping")
    if section:
        values = OmegaConf.select(values, key, default=None)
        if values is None:
            raise ConfigError(key, f"is not set in {path}")
    return as_settings(schema, values, key)
