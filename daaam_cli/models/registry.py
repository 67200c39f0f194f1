"""Model backends by name: tables of ``"module:Class"`` strings, imported on demand.

The protocols (:mod:`daaam_cli.models.describer`) import no backend, and the backends import
the protocols; this module sits above both and is the only place that names every backend,
the way rosbags maps storage names to plugin classes in one table. A backend class is built
with ``Class.from_config(cfg)``; a test or plugin may register any callable ``cfg → model``.
"""

from __future__ import annotations

import difflib
import importlib
import logging
from collections.abc import Callable
from typing import Any

from daaam_cli.errors import ConfigError, ModelMissingError

Factory = Callable[[Any], Any]

DESCRIBERS: dict[str, str | Factory] = {
    "attributes": "daaam_cli.models.attribute_describer:AttributeDescriber",
    "dam": "daaam_cli.models.dam_describer:DamDescriber",
    "hf": "daaam_cli.models.hf_describer:HFDescriber",
    "openai": "daaam_cli.models.openai_describer:OpenAIDescriber",
}
"""Describer backend name → ``"module:Class"`` (or a registered factory)."""


def resolve(entry: str | Factory) -> Factory:
    """The factory an entry names: ``"module:Class"`` → ``Class.from_config``; callables as they are."""
    if callable(entry):
        return entry
    module, name = entry.split(":")
    obj = getattr(importlib.import_module(module), name)
    return obj.from_config if hasattr(obj, "from_config") else obj  # type: ignore[no-any-return]


def lookup(table: dict[str, str | Factory], name: str, what: str) -> Factory:
    """The factory registered under ``name``; an unknown name is a ConfigError with a did-you-mean."""
    try:
        entry = table[name]
    except KeyError:
        close = difflib.get_close_matches(name, list(table), n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        raise ConfigError(f"{what} '{name}' is unknown; available: {', '.join(table)}{hint}") from None
    return resolve(entry)


def register_describer(name: str, factory: str | Factory) -> None:
    """Add a describer backend under ``name`` (a ``"module:Class"`` string or a factory)."""
    DESCRIBERS[name] = factory


def make_describer(cfg: Any = None) -> Any:
    """Build the :class:`~daaam_cli.models.describer.Describer` that ``cfg.backend`` names."""
    from daaam_cli.models.config import DescriberConfig

    cfg = cfg or DescriberConfig()
    return lookup(DESCRIBERS, cfg.backend, "describer backend")(cfg)


DETECTORS: dict[str, str | Factory] = {
    "yolox": "daaam_cli.models.yolox_detector:YoloxDetector",
}
"""Detector backend name → ``"module:Class"`` (or a registered factory). ``none``: no detector."""


MODEL_LOADERS: dict[str, str] = {
    "yolox-nano": "daaam_cli.models.yolox_detector:YoloxDetector",
}
"""Weights name (:data:`daaam_cli.models.files.MODEL_FILES`) → the class that loads it (``Class(path, model=name)``)."""


def model_loader(name: str) -> Callable[[Any], Any] | None:
    """A function that loads model ``name``'s file (raising ModelFileError when it cannot), or None."""
    entry = MODEL_LOADERS.get(name)
    if entry is None:
        return None
    module, cls = entry.split(":")

    def load(path: Any) -> Any:
        return getattr(importlib.import_module(module), cls)(path, model=name)

    return load


def register_detector(name: str, factory: str | Factory) -> None:
    """Add a detector backend under ``name`` (a ``"module:Class"`` string or a factory)."""
    DETECTORS[name] = factory


def make_detector(cfg: Any = None) -> Any:
    """Build the :class:`~daaam_cli.models.detector.Detector` that ``cfg.backend`` names; None for ``none``.

    Raises :class:`~daaam_cli.errors.ModelMissingError` when the weights are not found by lookup
    (callers warn and go on without classes) and :class:`~daaam_cli.errors.ModelFileError` when a
    file is unreadable or an explicit path is wrong.
    """
    from daaam_cli.models.config import DetectorConfig

    cfg = cfg or DetectorConfig()
    if cfg.backend == "none":
        return None
    return lookup(DETECTORS, cfg.backend, "detector backend")(cfg)


def load_detector(cfg: Any) -> tuple[Any, dict[str, Any]]:
    """(detector or None, status for the stage summary and ``run.json``). Weights that are not
    found by lookup (or unreadable there) warn once and give no detector; an explicit bad file is an error."""
    if cfg.backend == "none":
        return None, {"ran": False, "reason": "detector.backend is 'none'"}
    try:
        detector = make_detector(cfg)
    except ModelMissingError as exc:
        logging.getLogger(__name__).warning("no object classes: %s", exc)
        return None, {"ran": False, "backend": cfg.backend, "model": cfg.model, "reason": str(exc)}
    return detector, {"ran": True, "backend": cfg.backend, "model": cfg.model,
                      "model_path": str(getattr(detector, "path", "") or "")}
