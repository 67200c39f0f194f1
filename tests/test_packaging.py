"""The wheel is the tool: built from the sdist, installed non-editable into a fresh virtual
environment (its dependencies reused from the project's venv, so no second torch), and run from
a folder outside the checkout, it simulates a recording and maps it into the same scene graph
as the editable install does."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tarfile
from pathlib import Path

import pytest
from conftest import REPO

pytestmark = pytest.mark.slow


def _sources(dst: Path) -> Path:
    """What the sdist is made of, copied away from the checkout (building writes egg-info)."""
    dst.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy2(REPO / name, dst / name)
    shutil.copytree(REPO / "daaam_cli", dst / "daaam_cli", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return dst


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONSTARTUP")}
    env.setdefault("HF_HUB_OFFLINE", "1")
    return env


def _run(args: list[str | Path], cwd: Path, timeout: float = 240) -> subprocess.CompletedProcess[str]:
    done = subprocess.run([str(a) for a in args], cwd=cwd, env=_env(), capture_output=True, text=True,
                          timeout=timeout)
    assert done.returncode == 0, f"{' '.join(map(str, args))} failed:\n{done.stdout[-2000:]}\n{done.stderr[-3000:]}"
    return done


def _graph(path: Path) -> dict:
    doc = json.loads(path.read_text())
    doc.pop("metadata", None)  # where the run was
    return doc


def test_the_wheel_from_the_sdist_works_without_the_checkout(tmp_path):
    pytest.importorskip("build", reason="the packaging check needs `build` (the test extra)")
    dist = tmp_path / "dist"
    _run([sys.executable, "-m", "build", "--no-isolation", "--outdir", dist, _sources(tmp_path / "src")], tmp_path)
    sdists, wheels = sorted(dist.glob("daaam-*.tar.gz")), sorted(dist.glob("daaam-*.whl"))
    assert len(sdists) == 1 and len(wheels) == 1  # `build` makes the wheel from the unpacked sdist
    with tarfile.open(sdists[0]) as tar:
        names = tar.getnames()
    assert any(n.endswith("daaam_cli/configs/default.yaml") for n in names)
    assert any(n.endswith("/LICENSE") for n in names)

    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", venv], tmp_path)
    py = venv / "bin" / "python"
    _run([sys.executable, "-m", "pip", "--python", py, "install", "--no-deps", "--no-index", "-q", wheels[0]], tmp_path)
    site = Path(_run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], tmp_path).stdout.strip())
    # the dependencies come from the project's venv: a path line, so its editable-install hook stays off
    (site / "_daaam_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")

    work = tmp_path / "work"  # no checkout here or on the path
    work.mkdir()
    daaam = venv / "bin" / "daaam"
    where = _run([py, "-c", "import daaam_cli; print(daaam_cli.__file__)"], work).stdout.strip()
    assert Path(where).is_relative_to(venv), where
    from daaam_cli import __version__

    assert _run([daaam, "--version"], work).stdout.strip() == f"daaam {__version__}"
    meta = _run([py, "-c", "import importlib.metadata as m; d = m.distribution('daaam'); "
                 "print(d.version, d.metadata['License-Expression'], d.metadata['Requires-Python'])"], work)
    assert meta.stdout.split() == [__version__, "MIT", ">=3.11"]
    assert "Usage" in _run([daaam, "--help"], work).stdout
    shown = _run([daaam, "config", "show"], work).stdout
    assert "sync_tolerance_s: 0.02" in shown and "describe:" in shown
    assert _run([daaam, "config", "defaults"], work).stdout == (REPO / "daaam_cli" / "configs" / "default.yaml").read_text()

    _run([daaam, "sim", "--out", "S", "--preset", "small", "--max-frames", "30"], work)
    assert json.loads((work / "S" / "ground_truth.json").read_text())["num_frames"] == 30
    editable = shutil.which("daaam", path=str(Path(sys.executable).parent)) or "daaam"
    runs = [subprocess.Popen([str(exe), "run", "S/recording.mcap", "--out", out], cwd=work, env=_env(),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for exe, out in ((daaam, "R"), (editable, "R_editable"))]
    for p in runs:
        stdout, stderr = p.communicate(timeout=300)
        assert p.returncode == 0, f"{p.args}:\n{stdout[-2000:]}\n{stderr[-3000:]}"
    assert _graph(work / "R" / "export" / "scene_graph.json") == _graph(work / "R_editable" / "export" / "scene_graph.json")
