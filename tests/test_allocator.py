"""The allocator settings the CLI applies (daaam_cli.core.allocator)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from daaam_cli.core import allocator

PROBE = """
import json, multiprocessing as mp, os, sys
from daaam_cli.core import allocator

def child(q):
    q.put({v: os.environ.get(v) for v in ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_")})

if __name__ == "__main__":
    applied = allocator.tune()
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    p = ctx.Process(target=child, args=(q,))
    p.start()
    seen = q.get(timeout=60)
    p.join()
    print(json.dumps({"applied": applied, "child": seen}))
"""


def _probe(tmp_path, env_extra: dict[str, str]) -> dict:
    script = tmp_path / "probe.py"
    script.write_text(PROBE)
    env = {k: v for k, v in __import__("os").environ.items() if not k.startswith("MALLOC_")}
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, check=True,
                         env={**env, **env_extra}, timeout=120)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt is Linux-only")
def test_tune_applies_here_and_reaches_spawned_processes(tmp_path):
    result = _probe(tmp_path, {})
    assert result["applied"] is True
    assert result["child"] == {"MALLOC_MMAP_THRESHOLD_": str(allocator.MMAP_THRESHOLD_BYTES),
                               "MALLOC_TRIM_THRESHOLD_": str(allocator.TRIM_THRESHOLD_BYTES)}


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt is Linux-only")
def test_a_value_the_user_set_wins(tmp_path):
    result = _probe(tmp_path, {"MALLOC_TRIM_THRESHOLD_": "1048576"})
    assert result["applied"] is True
    assert result["child"]["MALLOC_TRIM_THRESHOLD_"] == "1048576"
    assert result["child"]["MALLOC_MMAP_THRESHOLD_"] == str(allocator.MMAP_THRESHOLD_BYTES)
