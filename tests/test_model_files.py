"""Model weights files: lookup order, `daaam models list | path | fetch | verify`, atomic fetch with
a sha256 check (from a local HTTP server), and one-line errors without a network."""

from __future__ import annotations

import hashlib
import http.server
import shutil
import threading
from dataclasses import replace
from pathlib import Path

import pytest

from daaam_cli.errors import ModelFileError, ModelMissingError
from daaam_cli.models import files

SHARED_MODEL = Path(__file__).resolve().parents[2] / "shared" / "models" / "yolox_nano.onnx"


def _real_model() -> Path:
    if not SHARED_MODEL.is_file():
        pytest.skip(f"model weights '{SHARED_MODEL}' are absent (../shared/models beside the repository)")
    return SHARED_MODEL


@pytest.fixture
def no_models(monkeypatch, tmp_path):
    """No model anywhere: an empty $DAAAM_MODEL_DIR and an empty cache folder."""
    (tmp_path / "dir").mkdir()
    monkeypatch.setenv("DAAAM_MODEL_DIR", str(tmp_path / "dir"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    return tmp_path


def test_lookup_order_explicit_then_model_dir_then_cache(no_models, monkeypatch):
    tmp = no_models
    with pytest.raises(ModelMissingError, match="daaam models fetch yolox-nano"):
        files.locate("yolox-nano")
    cache = tmp / "cache" / "daaam" / "models"
    cache.mkdir(parents=True)
    (cache / "yolox_nano.onnx").write_bytes(b"cache")
    assert files.locate("yolox-nano") == cache / "yolox_nano.onnx"
    (tmp / "dir" / "yolox_nano.onnx").write_bytes(b"dir")
    assert files.locate("yolox-nano") == tmp / "dir" / "yolox_nano.onnx"
    explicit = tmp / "mine.onnx"
    explicit.write_bytes(b"mine")
    assert files.locate("yolox-nano", explicit) == explicit
    with pytest.raises(ModelFileError, match="does not exist"):
        files.locate("yolox-nano", tmp / "absent.onnx")
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert files.cache_dir() == Path.home() / ".cache" / "daaam" / "models"
    with pytest.raises(Exception, match="unknown model 'yolox-nan'; known: yolox-nano; did you mean 'yolox-nano'"):
        files.known("yolox-nan")


def test_verify_a_good_copy_and_corrupted_ones(daaam, no_models):
    real = _real_model()
    good = no_models / "dir" / "yolox_nano.onnx"
    shutil.copyfile(real, good)
    rc, out, _ = daaam("models", "verify", "yolox-nano")
    assert rc == 0 and "ok  yolox-nano" in out and "sha256 matches" in out
    rc, out, _ = daaam("models", "path", "yolox-nano")
    assert rc == 0 and out.strip() == str(good)
    rc, out, _ = daaam("models", "list")
    assert rc == 0 and "yolox-nano" in out and "Apache-2.0" in out

    data = bytearray(real.read_bytes())
    data[len(data) // 2] ^= 0xFF  # one flipped byte: same size, another hash
    good.write_bytes(bytes(data))
    rc, _, err = daaam("models", "verify")
    assert rc == 2 and "sha256" in err and "corrupt" in err and "Traceback" not in err
    good.write_bytes(real.read_bytes()[:100_000])  # truncated
    rc, _, err = daaam("models", "verify", "yolox-nano")
    assert rc == 2 and "100,000 bytes, expected 3,713,911" in err
    assert len(err.strip().splitlines()) == 1
    good.unlink()
    rc, _, err = daaam("models", "verify")
    assert rc == 2 and "not found" in err
    rc, _, err = daaam("models", "path", "yolox-nano")
    assert rc == 2 and "daaam models fetch yolox-nano" in err


class _Served(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):  # keep the test output clean
        pass


@pytest.fixture
def http_folder(tmp_path):
    """A local HTTP server on 127.0.0.1 serving ``tmp_path / "www"``."""
    root = tmp_path / "www"
    root.mkdir()
    handler = lambda *a, **k: _Served(*a, directory=str(root), **k)  # noqa: E731
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield root, f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()


def test_fetch_checks_the_hash_and_writes_atomically(no_models, http_folder, monkeypatch):
    root, base = http_folder
    payload = b"weights " * 5000
    (root / "tiny.onnx").write_bytes(payload)
    entry = replace(files.MODEL_FILES["yolox-nano"], name="tiny", file_name="tiny.onnx", url=f"{base}/tiny.onnx",
                    sha256=hashlib.sha256(payload).hexdigest(), size_bytes=len(payload))
    monkeypatch.setitem(files.MODEL_FILES, "tiny", entry)
    path = files.fetch("tiny", progress=False)
    assert path == no_models / "cache" / "daaam" / "models" / "tiny.onnx" and path.read_bytes() == payload
    assert files.locate("tiny") == path

    # a download whose hash is wrong writes nothing, and leaves no partial file behind
    monkeypatch.setitem(files.MODEL_FILES, "tiny", replace(entry, sha256="0" * 64))
    target = no_models / "other"
    with pytest.raises(ModelFileError, match="expected 0000000000000000"):
        files.fetch("tiny", target, progress=False)
    assert list(target.iterdir()) == []


def test_fetch_without_a_network_names_the_url_and_the_folder(daaam, no_models, http_folder, monkeypatch):
    _, base = http_folder
    entry = replace(files.MODEL_FILES["yolox-nano"], url=f"{base}/missing/yolox_nano.onnx")
    monkeypatch.setitem(files.MODEL_FILES, "yolox-nano", entry)
    rc, _, err = daaam("models", "fetch", "yolox-nano", "--dir", no_models / "here")
    assert rc == 2 and "Traceback" not in err
    text = " ".join(err.split())
    assert entry.url in text and str(no_models / "here") in text and "yolox_nano.onnx" in text
    assert not any((no_models / "here").iterdir())
