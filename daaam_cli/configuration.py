"""Typed configuration: nested dataclasses loaded strictly from YAML.

Each stage owns a dataclass in its package's ``config.py``; :class:`DaaamConfig` composes
them. Loading is strict: an unknown key is an error that suggests the nearest known key,
and a value of the wrong type is an error naming the dotted path. ``--set a.b=value``
overrides are parsed as YAML scalars and applied after the file.
"""

from __future__ import annotations

import dataclasses
import difflib
import textwrap
import types
import typing
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any

from daaam_cli.core.config_fields import config_hash, doc, to_dict
from daaam_cli.errors import ConfigError

__all__ = ["CONFIG_DIR", "DEFAULT_CONFIG_PATH", "config_hash", "defaults_yaml", "describe_fields", "doc",
           "load_config", "packaged_configs", "parse_override", "to_dict"]

CONFIG_DIR: Traversable = resources.files("daaam_cli").joinpath("configs")
"""The packaged configs (package data, so a wheel has them): ``default.yaml``, the simulator
presets ``sim_<name>.yaml``, ``handheld.yaml``. The checkout's top-level ``configs/`` points here."""
DEFAULT_CONFIG_PATH: Traversable = CONFIG_DIR.joinpath("default.yaml")


def packaged_configs(prefix: str = "") -> list[str]:
    """Names (without ``.yaml``) of the packaged configs whose names start with ``prefix``."""
    return sorted(f.name[:-len(".yaml")] for f in CONFIG_DIR.iterdir()
                  if f.name.endswith(".yaml") and f.name.startswith(prefix) and f.is_file())


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _coerce(value: Any, tp: Any, path: str) -> Any:
    """Check/convert ``value`` against the annotation ``tp``; raise ConfigError on mismatch."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if not isinstance(value, dict):
            raise ConfigError(f"config '{path}': expected a mapping, found {value!r}")
        return _build(tp, value, path)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, path)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(f"config '{path}': value {value!r} fits none of {tp}")
    if origin is typing.Literal:
        if value not in args:
            choices = ", ".join(repr(a) for a in args)
            raise ConfigError(f"config '{path}': {value!r} is not one of {choices}")
        return value
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"config '{path}': expected a list, found {value!r}")
        item_tp = args[0] if args else Any
        items = [_coerce(v, item_tp, f"{path}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"config '{path}': expected a mapping, found {value!r}")
        return dict(value)
    if tp is Any:
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"config '{path}': expected a number, found {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"config '{path}': expected an integer, found {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"config '{path}': expected true or false, found {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"config '{path}': expected a string, found {value!r}")
        return value
    if isinstance(tp, type) and not isinstance(value, tp):
        raise ConfigError(f"config '{path}': expected {_type_name(tp)}, found {value!r}")
    return value


def _build(cls: type, values: dict[str, Any], path: str) -> Any:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in values.items():
        where = f"{path}.{key}" if path else str(key)
        if key not in fields:
            close = difflib.get_close_matches(str(key), list(fields), n=1)
            hint = f"; did you mean '{close[0]}'?" if close else f"; known keys: {', '.join(fields)}"
            raise ConfigError(f"unknown config key '{where}'{hint}")
        kwargs[key] = _coerce(value, hints[key], where)
    try:
        return cls(**kwargs)
    except ValueError as exc:  # a section's own checks (__post_init__) are config errors too
        raise ConfigError(f"config: {exc}") from None


def _merge(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in update.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def parse_override(text: str) -> tuple[list[str], Any]:
    """Parse ``key.path=value`` into (``["key", "path"]``, YAML-parsed value)."""
    import yaml

    if "=" not in text:
        raise ConfigError(f"--set '{text}': expected key.path=value")
    key, raw = text.split("=", 1)
    parts = [p for p in key.strip().split(".") if p]
    if not parts:
        raise ConfigError(f"--set '{text}': empty key")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as exc:
        raise ConfigError(f"--set '{text}': value is not valid YAML ({exc})") from None
    return parts, value


def _read_yaml(path: Path | Traversable) -> dict[str, Any]:
    import yaml

    if not path.is_file():
        raise ConfigError(f"config file '{path}' does not exist")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"config file '{path}' is not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"config file '{path}': expected a mapping at the top level")
    return data


def _prune_unknown(cls: type, data: dict[str, Any], path: str = "", dropped: list[str] | None = None) -> dict[str, Any]:
    """Drop keys the dataclass does not know (a run's saved config from another daaam version)."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    out: dict[str, Any] = {}
    for key, value in data.items():
        where = f"{path}.{key}" if path else str(key)
        if key not in names:
            if dropped is not None:
                dropped.append(where)
            continue
        tp = hints[key]
        if dataclasses.is_dataclass(tp) and isinstance(value, dict):
            value = _prune_unknown(tp, value, where, dropped)  # type: ignore[arg-type]
        out[key] = value
    return out


def load_config(
    path: Path | None = None,
    overrides: list[str] | tuple[str, ...] = (),
    base: dict[str, Any] | None = None,
) -> Any:
    """Build a :class:`DaaamConfig` from defaults, an optional YAML file and overrides.

    The packaged ``configs/default.yaml`` is always read first; ``path`` (if given) is merged on top,
    then ``base`` (e.g. a resolved config saved in a run directory), then ``overrides``.
    """
    from daaam_cli.config_schema import DaaamConfig

    data = _read_yaml(DEFAULT_CONFIG_PATH)
    if base:  # a run's saved config: written by daaam, possibly an older one
        import logging

        dropped: list[str] = []
        data = _merge(data, _prune_unknown(DaaamConfig, base, dropped=dropped))
        if dropped:
            more = f" and {len(dropped) - 3} more" if len(dropped) > 3 else ""
            logging.getLogger(__name__).warning(
                "ignoring %d key(s) of the run's saved config unknown to this daaam: %s%s",
                len(dropped), ", ".join(dropped[:3]), more)
    if path is not None:
        data = _merge(data, _read_yaml(Path(path)))
    for text in overrides:
        parts, value = parse_override(text)
        patch: dict[str, Any] = {parts[-1]: value}
        for part in reversed(parts[:-1]):
            patch = {part: patch}
        data = _merge(data, patch)
    return _build(DaaamConfig, data, "")


def describe_fields(cls: type, prefix: str = "") -> list[tuple[str, str, str]]:
    """(dotted key, default, doc) for every leaf field, for documentation and ``--help``."""
    rows = []
    for f in dataclasses.fields(cls):
        key = f"{prefix}{f.name}"
        tp = typing.get_type_hints(cls)[f.name]
        if dataclasses.is_dataclass(tp):
            rows.extend(describe_fields(tp, key + "."))
        else:
            default = f.default if f.default is not dataclasses.MISSING else (
                f.default_factory() if f.default_factory is not dataclasses.MISSING else None  # type: ignore[misc]
            )
            rows.append((key, repr(default), f.metadata.get("doc", "")))
    return rows


def defaults_yaml() -> str:
    """The packaged ``default.yaml``: every key of :class:`DaaamConfig` with its default and its
    documentation as a comment (``daaam config defaults`` prints it; a test checks the file
    is this text, so the YAML and the dataclasses never drift apart)."""
    import yaml

    from daaam_cli.config_schema import DaaamConfig

    lines = ["# daaam default configuration: every key, its default and what it means.",
             "# Generated from the dataclasses (daaam_cli/<stage>/config.py) by `daaam config defaults`;",
             "# edit those, not this file. A config given with --config only needs the keys it changes."]

    def emit(cls: type, indent: int) -> None:
        hints = typing.get_type_hints(cls)
        pad = "  " * indent
        defaults = cls()
        for f in dataclasses.fields(cls):
            text = f.metadata.get("doc", "")
            if dataclasses.is_dataclass(hints[f.name]):
                if text:
                    lines.extend(pad + "# " + t for t in textwrap.wrap(text, 100 - len(pad)))
                lines.append(f"{pad}{f.name}:")
                emit(hints[f.name], indent + 1)
                continue
            value = to_dict(defaults)[f.name] if dataclasses.is_dataclass(defaults) else None
            dumped = yaml.safe_dump(value, default_flow_style=True, width=10**6).strip()
            if dumped.endswith("\n..."):
                dumped = dumped[:-4].strip()
            dumped = dumped.removesuffix("...").strip()
            if text:
                lines.extend(pad + "# " + t for t in textwrap.wrap(text, 100 - len(pad)))
            lines.append(f"{pad}{f.name}: {dumped}")

    emit(DaaamConfig, 0)
    return "\n".join(lines) + "\n"
