"""Helpers every config dataclass and stage uses: field docs and the config hash.

This module imports nothing of the package, so any layer can use it without forming an
import circle with the loader (:mod:`daaam_cli.configuration`), which composes every
stage's config.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from typing import Any


def doc(text: str, *, affects_results: bool = True) -> dict[str, Any]:
    """Field metadata holding the field's documentation (shown by ``daaam config``).

    ``affects_results=False`` marks a setting that changes how a stage runs but never what it
    writes (e.g. its number of threads): it is left out of :func:`config_hash`, so changing it
    does not make a finished stage stale.
    """
    return {"doc": text} if affects_results else {"doc": text, "hash": False}


def _hashed(section: Any) -> Any:
    if dataclasses.is_dataclass(section) and not isinstance(section, type):
        return {f.name: _hashed(getattr(section, f.name)) for f in dataclasses.fields(section)
                if f.metadata.get("hash", True)}
    if isinstance(section, (list, tuple)):
        return [_hashed(v) for v in section]
    if isinstance(section, dict):
        return {k: _hashed(v) for k, v in section.items()}
    return section


def to_dict(cfg: Any) -> dict[str, Any]:
    """The config as plain JSON/YAML-able data."""
    return dataclasses.asdict(cfg)


def config_hash(section: Any) -> str:
    """A short stable hash of a config (or a section of one)."""
    blob = json.dumps(_hashed(section), sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]
