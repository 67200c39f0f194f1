"""Options every command shares, injected by :func:`command` into each command's signature."""

from __future__ import annotations

import functools
import inspect
import logging
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Optional

import typer


@dataclass
class GlobalOptions:
    config: Path | None = None
    set: list[str] = field(default_factory=list)
    force: bool = False
    verbose: int = 0
    debug: bool = False

    def load_config(self) -> Any:

        return self.load_config_for(None)

    def load_config_for(self, run: Path | None) -> Any:
        """Defaults ← the run's saved config (if any) ← ``--config`` ← ``--set``."""
        from daaam_cli.configuration import load_config

        base = None
        if run is not None:
            attach_run_log(Path(run))
            saved = Path(run) / "config.yaml"
            if saved.is_file():
                import yaml

                base = yaml.safe_load(saved.read_text()) or None
        from daaam_cli.core.workers import set_workers

        cfg = load_config(self.config, self.set, base=base)
        set_workers(cfg.runtime.workers)
        return cfg


COMMAND_LINE: list[str] = []  # the arguments of the running command (set by cli.main.main)


class _RunLogHandler(logging.Handler):
    """Appends records to RUN/run.log: daaam's own from DEBUG up, other libraries' from INFO up
    (matplotlib alone logs hundreds of font-matching lines). Records from before the run
    directory exists (the command line of a run into a new folder) wait for it, the first
    ``_EARLY`` of them."""

    _EARLY = 200

    def __init__(self, run: Path):
        super().__init__(logging.DEBUG)
        self.path = run / "run.log"
        self.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
        self._waiting: list[str] = []

    def filter(self, record: logging.LogRecord) -> bool:
        return (record.levelno >= logging.INFO or record.name.startswith("daaam")) and super().filter(record)

    def emit(self, record: logging.LogRecord) -> None:
        line = self.format(record) + "\n"
        if not self.path.parent.is_dir():
            if len(self._waiting) < self._EARLY:
                self._waiting.append(line)
            return
        self._write("".join(self._waiting) + line)

    def flush(self) -> None:
        """Write what waited for the run folder once it exists (``logging`` flushes at exit)."""
        if self._waiting and self.path.parent.is_dir():
            self._write("".join(self._waiting))

    def _write(self, text: str) -> None:
        try:
            with self.path.open("a", encoding="utf-8") as fh:
                fh.write(text)
            self._waiting.clear()
        except OSError:
            pass


def attach_run_log(run: Path) -> None:
    """Log everything (tracebacks of failures included) to RUN/run.log from now on."""
    root = logging.getLogger()
    if any(isinstance(h, _RunLogHandler) and h.path.parent == run for h in root.handlers):
        return
    root.addHandler(_RunLogHandler(run))
    root.setLevel(min(root.level or logging.WARNING, logging.DEBUG))
    logging.getLogger("daaam").info("daaam %s", " ".join(COMMAND_LINE))


def log_failure(message: str) -> None:
    """Write a failure with its traceback to the run log only (the console gets one line)."""
    record = logging.getLogger("daaam").makeRecord("daaam", logging.ERROR, __file__, 0, message, (), sys.exc_info())
    for handler in logging.getLogger().handlers:
        if isinstance(handler, _RunLogHandler):
            handler.handle(record)


_COMMON = [
    inspect.Parameter("config", inspect.Parameter.KEYWORD_ONLY, default=None, annotation=Annotated[
        Optional[Path], typer.Option("--config", help="YAML config merged over configs/default.yaml.",
                                     rich_help_panel="Common options")]),
    inspect.Parameter("set_", inspect.Parameter.KEYWORD_ONLY, default=None, annotation=Annotated[
        Optional[list[str]], typer.Option("--set", help="Override a config value: key.path=value (repeatable).",
                                          rich_help_panel="Common options")]),
    inspect.Parameter("force", inspect.Parameter.KEYWORD_ONLY, default=False, annotation=Annotated[
        bool, typer.Option("--force", help="Rerun stages even if their outputs are up to date.",
                           rich_help_panel="Common options")]),
    inspect.Parameter("verbose", inspect.Parameter.KEYWORD_ONLY, default=0, annotation=Annotated[
        int, typer.Option("--verbose", "-v", count=True, help="More log output (-vv for debug).",
                          rich_help_panel="Common options")]),
    inspect.Parameter("debug", inspect.Parameter.KEYWORD_ONLY, default=False, annotation=Annotated[
        bool, typer.Option("--debug", help="Show tracebacks for errors.", rich_help_panel="Common options")]),
]


def command(func: Callable[..., Any]) -> Callable[..., Any]:
    """Add the common options to a command; the function receives ``opts: GlobalOptions``."""
    import typing

    sig = inspect.signature(func)
    hints = typing.get_type_hints(func, include_extras=True)  # resolve string annotations now
    params = [p.replace(annotation=hints.get(p.name, p.annotation))
              for p in sig.parameters.values() if p.name != "opts"]

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from daaam_cli.cli.console import setup_logging

        opts = GlobalOptions(
            config=kwargs.pop("config", None),
            set=list(kwargs.pop("set_", None) or []),
            force=kwargs.pop("force", False),
            verbose=kwargs.pop("verbose", 0),
            debug=kwargs.pop("debug", False),
        )
        setup_logging(opts.verbose)
        return func(*args, opts=opts, **kwargs)

    wrapper.__signature__ = sig.replace(parameters=params + _COMMON)  # type: ignore[attr-defined]
    return wrapper
