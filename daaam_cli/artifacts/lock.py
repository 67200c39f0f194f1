"""One writer per run folder: ``RUN/.daaam.lock`` names who writes (pid, host, command, start time).

A stage takes the lock when it is about to write (a stage that is up to date writes nothing and
needs none), so readers (search, serve, a no-op export) never wait. Inside a command
(:func:`command_scope`, entered by the CLI's error boundary) the lock, once taken, is held until
the command ends, so two ``daaam run`` on one folder never interleave their stages; outside one
(library use) a stage holds it for its own duration.

A lock whose pid is dead on this host is stale (a run killed with SIGKILL): it is taken over
and the takeover is noted in the run log. A lock held by a live process, or by another host
(where this one cannot tell), stops the second writer at once with one line naming the holder.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from daaam_cli.errors import ConfigError

LOCK_NAME = ".daaam.lock"


class RunLockedError(ConfigError):
    """Another process writes this run folder (a user error: exit 2, one line)."""


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, someone else's
        return True
    return True


def _describe(holder: dict[str, Any]) -> str:
    started = holder.get("started_unix")
    when = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(started)) if isinstance(started, (int, float)) else "?"
    return (f"pid {holder.get('pid', '?')} on {holder.get('host', '?')} "
            f"(`{holder.get('command', '?')}`, since {when})")


class _Registry:
    """The locks this process holds: path → depth (re-entrant), and whether a command scope is open."""

    def __init__(self) -> None:
        self.held: dict[Path, int] = {}
        self.scopes = 0
        self.command = " ".join(["daaam", *sys.argv[1:]])[:300]
        self.mutex = threading.RLock()


_REGISTRY = _Registry()


def _read(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
        return data if isinstance(data, dict) else {}
    except (OSError, json.JSONDecodeError):
        return {}


def _create(path: Path, record: dict[str, Any]) -> bool:
    """Write the lock file only if none exists (atomic on a local file system)."""
    try:
        fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:
        return False
    with os.fdopen(fd, "w") as f:
        json.dump(record, f)
    return True


def acquire(run_path: Path, note: Any = None) -> None:
    """Take (or re-enter) the run folder's lock; ``note(text)`` is told about a stale takeover."""
    run_path = Path(run_path).resolve()
    with _REGISTRY.mutex:
        if run_path in _REGISTRY.held:
            _REGISTRY.held[run_path] += 1
            return
        run_path.mkdir(parents=True, exist_ok=True)
        lock = run_path / LOCK_NAME
        me = {"pid": os.getpid(), "host": socket.gethostname(), "command": _REGISTRY.command,
              "started_unix": time.time()}
        for _ in range(3):
            if _create(lock, me):
                _REGISTRY.held[run_path] = 1
                return
            holder = _read(lock)
            if not holder:  # being written this instant, or garbage: look again
                time.sleep(0.05)
                holder = _read(lock)
            same_host = holder.get("host") == me["host"]
            pid = holder.get("pid")
            if holder and same_host and isinstance(pid, int) and pid == os.getpid():
                break  # ours from an earlier command of this process that did not release it
            if holder and (not same_host or not isinstance(pid, int) or _pid_alive(pid)):
                raise RunLockedError(f"'{run_path}' is being written by {_describe(holder)}; wait for it to "
                                     f"finish or stop it (if it is gone, remove {lock})")
            # stale: its process is dead on this host (or the file is unreadable): take it over
            with contextlib.suppress(FileNotFoundError):
                lock.unlink()
            if note is not None:
                note(f"took over a stale lock of {_describe(holder) if holder else 'an unreadable lock file'}")
        else:
            raise RunLockedError(f"could not take the lock {lock}: another writer keeps replacing it")
        lock.write_text(json.dumps(me))
        _REGISTRY.held[run_path] = 1


def release(run_path: Path) -> None:
    """Leave the lock once; inside a command scope it stays held until the scope ends."""
    run_path = Path(run_path).resolve()
    with _REGISTRY.mutex:
        depth = _REGISTRY.held.get(run_path)
        if depth is None:
            return
        if depth > 1 or _REGISTRY.scopes:
            _REGISTRY.held[run_path] = max(1, depth - 1)
            return
        _drop(run_path)


def _drop(run_path: Path) -> None:
    _REGISTRY.held.pop(run_path, None)
    lock = run_path / LOCK_NAME
    if _read(lock).get("pid") == os.getpid():
        with contextlib.suppress(FileNotFoundError):
            lock.unlink()


@contextlib.contextmanager
def holding(run_path: Path, note: Any = None) -> Iterator[None]:
    acquire(run_path, note)
    try:
        yield
    finally:
        release(run_path)


@contextlib.contextmanager
def command_scope(command: str | None = None) -> Iterator[None]:
    """Hold every lock taken inside until the command ends (the CLI wraps each command in one)."""
    with _REGISTRY.mutex:
        _REGISTRY.scopes += 1
        if command:
            _REGISTRY.command = command[:300]
    try:
        yield
    finally:
        with _REGISTRY.mutex:
            _REGISTRY.scopes -= 1
            if not _REGISTRY.scopes:
                for path in list(_REGISTRY.held):
                    _drop(path)


def holder_of(run_path: Path) -> dict[str, Any] | None:
    """Who holds the lock of a run folder, if anyone (for status displays)."""
    lock = Path(run_path) / LOCK_NAME
    return _read(lock) or None if lock.exists() else None
