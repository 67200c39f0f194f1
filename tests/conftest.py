"""Shared fixtures. Real test data lives in ../shared/data beside the repository (never copied in)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MPLCONFIGDIR", str(REPO / ".cache" / "matplotlib"))
os.environ.setdefault("HF_HOME", str(REPO / ".cache" / "hf"))


def shared_data(rel: str) -> Path:
    """Path under ../shared/data, or skip the test with the reason when it is absent."""
    path = SHARED_DATA / rel
    if not path.exists():
        pytest.skip(f"test data '{path}' is absent (expected ../shared/data beside the repository)")
    return path


@pytest.fixture
def daaam(capsys):
    """Run the daaam CLI in-process: ``rc, out, err = daaam("ingest", src, "--out", run)``."""
    from daaam_cli.cli.main import main

    def _run(*args: object) -> tuple[int, str, str]:
        capsys.readouterr()
        rc = main([str(a) for a in args])
        captured = capsys.readouterr()
        return rc, captured.out, captured.err

    return _run
