"""The project's exception tree.

Every error a user can cause derives from :class:`DaaamError`. The CLI's single error
boundary (``daaam_cli.cli.main``) prints such errors as one line and exits with code 2;
anything else is a bug and shows a traceback only with ``--debug``.
"""

from __future__ import annotations


class DaaamError(Exception):
    """Base class of all known, user-facing errors."""

    exit_code = 2


class InputError(DaaamError):
    """A source recording or input file is missing, malformed or of an unknown layout."""


class ConfigError(DaaamError):
    """A configuration file or ``--set`` override is invalid."""


class ArtifactError(DaaamError):
    """A run-directory artifact is missing, corrupt or of an incompatible version."""


class MissingExtraError(DaaamError):
    """An optional backend was requested but its package is not installed."""


class NotBuiltError(DaaamError):
    """A command of the design that this version does not implement yet."""


class EndpointError(DaaamError):
    """A configured model endpoint (OpenAI-compatible server) failed or is absent."""


class ModelFileError(DaaamError):
    """A model weights file is missing, truncated, corrupt or of the wrong kind."""


class ModelMissingError(ModelFileError):
    """A model weights file was not found in any of the places daaam looks."""
