"""Describers: protocol, registry, batching queue, and every backend's code path.

``attributes`` runs for real; ``hf`` runs a tiny random LLaVA built in code (tests/tiny_vlm.py);
``openai`` talks to a protocol-faithful server on 127.0.0.1 (tests/fake_openai_server.py);
``dam`` is checked for a clean MissingExtraError (and skipped when the package is present
but no checkpoint is).
"""

from __future__ import annotations

import io
import os
import time

import numpy as np
import pytest
from fake_openai_server import FakeOpenAIServer, free_port

from daaam_cli.errors import ConfigError, EndpointError, MissingExtraError
from daaam_cli.models import colors
from daaam_cli.models.attribute_describer import (
    AttributeDescriber,
    FragmentAttributes,
    format_description,
    format_length,
)
from daaam_cli.models.config import DescriberConfig, EndpointConfig
from daaam_cli.models.describer import (
    BatchingDescriber,
    DescribeItem,
    DescribeQueue,
    Describer,
    describe_all,
)
from daaam_cli.models.registry import DESCRIBERS, make_describer

RNG_SEED = 7


# ------------------------------------------------------------------ helpers (test doubles live here)

class CountingDescriber:
    """A test double: 'item <n>' where n is the mask's pixel count; records batch sizes."""

    name = "counting"

    def __init__(self, max_batch: int = 1000) -> None:
        self.max_batch = max_batch
        self.calls: list[int] = []

    def describe(self, items: list[DescribeItem]) -> list[str]:
        assert len(items) <= self.max_batch
        self.calls.append(len(items))
        return [f"item {int(it.mask.sum())}" for it in items]


def _item(n_px: int, shape: tuple[int, int] = (20, 30)) -> DescribeItem:
    image = np.zeros((*shape, 3), np.uint8)
    mask = np.zeros(shape, bool)
    mask.flat[:n_px] = True
    return DescribeItem(image, mask)


def _shade(rgb: tuple[int, int, int], shade: np.ndarray, space: str, rng: np.random.Generator) -> np.ndarray:
    """Pixels of albedo ``rgb`` under shading factors ``shade`` (applied to sRGB or linear values) + noise."""
    c = np.asarray(rgb, float) / 255.0
    if space == "srgb":
        out = c[None] * shade[:, None]
    else:
        out = colors.linear_to_srgb(colors.srgb_to_linear(c)[None] * shade[:, None])
    out = out * 255.0 + rng.normal(0.0, 2.0, (len(shade), 3))
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


def _render(rgb: tuple[int, int, int], kind: str, brightness: float, space: str,
            rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A 64×64 frame (gray background) with a Lambertian-shaded sphere, 3-face box or flat patch."""
    n = 64
    y, x = np.mgrid[-1:1:n * 1j, -1:1:n * 1j]
    image = np.full((n, n, 3), 110, np.uint8)
    if kind == "sphere":
        mask = x * x + y * y < 0.8
        z = np.sqrt(np.clip(1 - x * x - y * y, 0, 1))
        light = np.array([0.4, -0.5, 0.77]) / np.linalg.norm([0.4, -0.5, 0.77])
        shade = 0.3 + 0.7 * np.clip(x * light[0] + y * light[1] + z * light[2], 0, 1)
    elif kind == "box":
        mask = (np.abs(x) < 0.8) & (np.abs(y) < 0.8)
        shade = np.where(y < -0.2, 1.0, np.where(x < 0.1, 0.75, 0.5))
    else:
        mask = (np.abs(x) < 0.7) & (np.abs(y) < 0.5)
        shade = np.ones_like(x)
    image[mask] = _shade(rgb, brightness * shade[mask], space, rng)
    return image, mask


def _shaded_accuracy(palette: dict[str, tuple[int, int, int]]) -> tuple[float, list[tuple[str, str, str, float]]]:
    rng = np.random.default_rng(RNG_SEED)
    describer = AttributeDescriber()
    ok, wrong = 0, []
    cases = [(name, kind, space, b) for name in palette for kind in ("sphere", "box", "flat")
             for space in ("srgb", "linear") for b in (0.55, 0.7, 0.85, 1.0)]
    for name, kind, space, b in cases:
        image, mask = _render(palette[name], kind, b, space, rng)
        got = describer.attributes([DescribeItem(image, mask)])[0].color
        if colors.canonical_color_name(got or "") == colors.canonical_color_name(name):
            ok += 1
        else:
            wrong.append((name, got or "", f"{kind}/{space}", b))
    return ok / len(cases), wrong


# ------------------------------------------------------------------ protocol, registry, queue

def test_registry_names_and_default_is_attributes():
    assert {"attributes", "dam", "hf", "openai"} <= set(DESCRIBERS)
    d = make_describer()
    assert d.name == "attributes" and isinstance(d, Describer)


def test_unknown_backend_suggests_the_nearest_name():
    with pytest.raises(ConfigError, match="did you mean 'openai'"):
        make_describer(DescriberConfig(backend="openia"))


def test_describe_item_checks_shapes():
    with pytest.raises(ValueError, match="mask"):
        DescribeItem(np.zeros((4, 5, 3), np.uint8), np.zeros((4, 4), bool))
    with pytest.raises(ValueError, match="image"):
        DescribeItem(np.zeros((4, 5), np.uint8), np.zeros((4, 5), bool))


def test_queue_waits_for_min_pending_then_describes_in_bounded_batches_in_order():
    inner = CountingDescriber()
    queue = DescribeQueue(inner, min_pending=32, max_batch=64)
    ids = [queue.submit(_item(i + 1), key=("frag", i)) for i in range(31)]
    assert ids == list(range(31))
    assert queue.flush() == [] and inner.calls == [] and not queue.ready
    for i in range(31, 150):
        queue.submit(_item(i + 1), key=("frag", i))
    assert queue.ready
    results = queue.flush()
    assert inner.calls == [64, 64, 22] and len(queue) == 0
    assert [r.id for r in results] == list(range(150))
    assert [r.key for r in results] == [("frag", i) for i in range(150)]
    assert all(r.text == f"item {r.id + 1}" for r in results)
    queue.submit(_item(5))
    assert queue.flush() == []
    tail = queue.flush(force=True)
    assert [(r.id, r.key, r.text) for r in tail] == [(150, 150, "item 5")]
    assert queue.stats.batch_sizes == [64, 64, 22, 1] and queue.stats.items == 151


def test_queue_respects_the_backends_own_batch_limit_and_keeps_items_on_failure():
    inner = CountingDescriber(max_batch=10)
    queue = DescribeQueue(inner, min_pending=1, max_batch=64)
    queue.submit_many([_item(i + 1) for i in range(25)])
    assert len(queue.flush()) == 25 and inner.calls == [10, 10, 5]

    class Failing(CountingDescriber):
        def describe(self, items):
            raise RuntimeError("model crashed")

    failing = DescribeQueue(Failing(), min_pending=1)
    failing.submit_many([_item(1), _item(2)])
    with pytest.raises(RuntimeError):
        failing.flush(force=True)
    assert len(failing) == 2


def test_batching_describer_and_describe_all_keep_order():
    inner = CountingDescriber()
    batching = BatchingDescriber(inner, max_batch=4)
    texts = batching.describe([_item(i + 1) for i in range(10)])
    assert texts == [f"item {i + 1}" for i in range(10)] and inner.calls == [4, 4, 2]
    assert isinstance(batching, Describer)
    assert describe_all(CountingDescriber(), [_item(3), _item(1)], max_batch=1) == ["item 3", "item 1"]


# ------------------------------------------------------------------ attributes backend

def test_palette_lab_matches_opencv_and_ciede2000_reference_values():
    import cv2

    srgb = colors.DEFAULT_PALETTE.srgb8.astype(np.float32) / 255.0
    cv_lab = cv2.cvtColor(srgb[None], cv2.COLOR_RGB2Lab)[0]
    assert np.abs(cv_lab - colors.DEFAULT_PALETTE.lab).max() < 0.5
    # Sharma, Wu & Dalal (2005) test pairs.
    assert colors.delta_e_2000(np.array([50, 2.6772, -79.7751]), np.array([50, 0, -82.7485])) == pytest.approx(
        2.0425, abs=1e-4)
    assert colors.delta_e_2000(np.array([50, 2.5, 0]), np.array([73, 25, -18])) == pytest.approx(27.1492, abs=1e-4)


def test_shaded_renders_of_every_palette_colour_are_named_right():
    accuracy, wrong = _shaded_accuracy(colors.PALETTE_SRGB)
    assert accuracy >= 0.9, wrong


def test_simulator_palette_names_agree_and_its_shaded_renders_are_named_right():
    try:
        from daaam_cli.sim.objects import PALETTE as SIM_PALETTE
    except ImportError:
        pytest.skip("daaam_cli.sim.objects.PALETTE is not there yet")
    unknown = [n for n in SIM_PALETTE if colors.canonical_color_name(n) not in colors.PALETTE_SRGB]
    assert not unknown, f"simulator colours missing from the describer palette: {unknown}"
    accuracy, wrong = _shaded_accuracy(SIM_PALETTE)
    assert accuracy >= 0.9, wrong


def test_two_coloured_object_names_both_colours():
    image = np.zeros((60, 60, 3), np.uint8)
    image[:, :30] = colors.PALETTE_SRGB["red"]
    image[:, 30:] = colors.PALETTE_SRGB["white"]
    attrs = AttributeDescriber().attributes([DescribeItem(image, np.ones((60, 60), bool))])[0]
    assert {name for name, _ in attrs.colors} == {"red", "white"}


def test_attribute_sentence_has_colour_size_shape_and_placement():
    image = np.full((120, 160, 3), 90, np.uint8)
    image[20:100, 50:100] = (205, 40, 38)
    mask = np.zeros((120, 160), bool)
    mask[20:100, 50:100] = True
    item = DescribeItem(image, mask, size_xyz_m=np.array([0.5, 0.45, 0.9]), height_above_floor_m=0.0,
                        nearby=["table"])
    text = make_describer().describe([item])[0]
    assert text == "a red box-like object about 0.9 m tall and 0.5 m wide, standing on the floor near the table"
    mug = DescribeItem(image, mask, size_xyz_m=np.array([0.08, 0.08, 0.1]), height_above_floor_m=0.76,
                       support="the table")
    assert make_describer().describe([mug])[0].endswith("on the table, 0.76 m above the floor")


@pytest.mark.parametrize("size, expected", [
    ((2.0, 1.0, 0.02), "flat"),
    ((0.3, 0.3, 1.2), "tall"),
    ((2.2, 0.5, 0.6), "long"),
    ((0.6, 0.03, 0.5), "thin"),
    ((0.5, 0.4, 0.45), "box-like"),
])
def test_shape_words_from_extent(size, expected):
    image = np.full((50, 50, 3), 200, np.uint8)
    mask = np.zeros((50, 50), bool)
    mask[10:40, 10:40] = True
    attrs = AttributeDescriber().attributes([DescribeItem(image, mask, size_xyz_m=np.array(size))])[0]
    assert attrs.shape == expected


def test_round_mask_is_round_and_texts_without_geometry_still_name_colour():
    y, x = np.mgrid[:80, :80]
    mask = (x - 40) ** 2 + (y - 40) ** 2 < 30**2
    image = np.zeros((80, 80, 3), np.uint8)
    image[mask] = colors.PALETTE_SRGB["blue"]
    text = make_describer().describe([DescribeItem(image, mask, size_xyz_m=np.array([0.3, 0.3, 0.3]))])[0]
    assert text.startswith("a blue round object about 0.3 m tall")
    assert make_describer().describe([DescribeItem(image, mask)])[0].startswith("a blue round object")


def test_lengths_and_articles_read_naturally():
    assert [format_length(v) for v in (0.04, 0.095, 0.5, 0.9, 1.04, 2.26)] == [
        "4 cm", "0.1 m", "0.5 m", "0.9 m", "1.0 m", "2.3 m"]
    attrs = FragmentAttributes(colors=[("orange", 1.0)], height_above_floor_m=1.2)
    assert format_description(attrs) == "an orange object, 1.2 m above the floor"
    assert format_description(FragmentAttributes()) == "an object"


def test_attributes_are_fast_on_a_full_frame_with_many_masks():
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
    items = []
    for k in range(64):
        mask = np.zeros((480, 640), bool)
        r, c = divmod(k, 8)
        mask[r * 60:r * 60 + 50, c * 80:c * 80 + 70] = True
        items.append(DescribeItem(image, mask, size_xyz_m=np.array([0.4, 0.3, 0.5]), height_above_floor_m=0.0))
    describer = AttributeDescriber()
    describer.describe(items[:8])  # warm the colour cache
    t0 = time.perf_counter()
    texts = describer.describe(items)
    assert len(texts) == 64 and time.perf_counter() - t0 < 5.0


# ------------------------------------------------------------------ hf backend (tiny random model)

@pytest.fixture(scope="module")
def tiny_vlm(tmp_path_factory):
    pytest.importorskip("transformers")
    from tiny_vlm import build_tiny_llava

    return build_tiny_llava(tmp_path_factory.mktemp("tiny_llava"))


def _scene_items(n: int, seed: int = 0) -> list[DescribeItem]:
    rng = np.random.default_rng(seed)
    items = []
    for i in range(n):
        image = rng.integers(0, 256, (96, 128, 3), dtype=np.uint8)
        mask = np.zeros((96, 128), bool)
        mask[5 + 7 * i:40 + 9 * i, 10 + 11 * i:50 + 6 * i] = True
        items.append(DescribeItem(image, mask))
    return items


def test_hf_backend_batches_and_matches_one_by_one_greedy(tiny_vlm):
    cfg = DescriberConfig(backend="hf", model_path=str(tiny_vlm), max_new_tokens=6)
    describer = make_describer(cfg)
    assert describer.name == "hf" and isinstance(describer, Describer)
    assert describer.tokenizer.padding_side == "left"
    items = _scene_items(5)
    batched = describer.describe(items)
    assert len(batched) == 5 and all(isinstance(t, str) and t for t in batched)
    assert batched == [describer.describe([it])[0] for it in items]
    queue = DescribeQueue(describer, min_pending=2, max_batch=3)
    queue.submit_many(items)
    assert [r.text for r in queue.flush()] == batched and queue.stats.batch_sizes == [3, 2]


def test_hf_prompt_uses_the_chat_template_or_falls_back_to_the_image_token(tiny_vlm):
    from daaam_cli.models.hf_describer import HFDescriber

    describer = HFDescriber(tiny_vlm, prompt="describe the object", max_new_tokens=2)
    assert describer._text == "USER : <image> describe the object ASSISTANT :"
    describer.processor.chat_template = None
    describer.tokenizer.chat_template = None
    assert describer._build_prompt_text() == "<image>\ndescribe the object"
    crops = describer.prompt_images(_scene_items(1))
    assert crops[0].ndim == 3 and crops[0].dtype == np.uint8


def test_hf_backend_needs_a_local_folder(tmp_path):
    with pytest.raises(ConfigError, match="model_path"):
        make_describer(DescriberConfig(backend="hf"))
    with pytest.raises(ConfigError, match="not a folder"):
        make_describer(DescriberConfig(backend="hf", model_path=str(tmp_path / "absent")))


# ------------------------------------------------------------------ openai backend (fake server)

def _openai_cfg(base_url: str, **kw) -> DescriberConfig:
    endpoint = EndpointConfig(base_url=base_url, model="describe_anything_model",
                              **{k: kw.pop(k) for k in list(kw) if k in ("concurrency", "image_mode", "api_key_env")})
    return DescriberConfig(backend="openai", endpoint=endpoint, **kw)


def test_openai_backend_sends_rgba_frames_with_the_mask_as_alpha():
    def reply(payload, images):
        alpha = np.asarray(images[0])[..., 3]
        return f"region of {int((alpha == 255).sum())} px"

    items = _scene_items(5)
    with FakeOpenAIServer(expect_model="describe_anything_model", reply=reply) as server:
        describer = make_describer(_openai_cfg(server.base_url, concurrency=3, max_new_tokens=33))
        texts = describer.describe(items)
    assert texts == [f"region of {int(it.mask.sum())} px" for it in items]
    assert not server.errors and len(server.requests) == 5
    req = server.requests[0]
    assert req["model"] == "describe_anything_model" and req["max_tokens"] == 33
    parts = req["messages"][0]["content"]
    assert [p["type"] for p in parts] == ["image_url", "text"]
    assert parts[1]["text"] == "Describe the masked region in detail."
    for images in server.images:
        img = images[0]
        assert img.format == "PNG" and img.mode == "RGBA" and img.size == (128, 96)
    rgba = np.asarray(server.images[0][0])
    # Requests run concurrently; find the one of the first item by its alpha.
    matches = [np.array_equal(np.asarray(ims[0])[..., 3] > 0, items[0].mask) for ims in server.images]
    assert any(matches) and rgba.shape == (96, 128, 4)
    i = matches.index(True)
    assert np.array_equal(np.asarray(server.images[i][0])[..., :3], items[0].image)


def test_openai_highlight_mode_sends_an_rgb_focal_crop_and_a_bearer_key(monkeypatch):
    monkeypatch.setenv("DAAAM_TEST_KEY", "sekret")
    with FakeOpenAIServer() as server:
        describer = make_describer(_openai_cfg(server.base_url + "/v1", image_mode="highlight",
                                               api_key_env="DAAAM_TEST_KEY", prompt="What is it?"))
        assert describer.describe(_scene_items(1)) == ["described 1 image(s)"]
    assert server.images[0][0].mode == "RGB"
    assert server.headers[0].get("Authorization") == "Bearer sekret"
    assert server.requests[0]["messages"][0]["content"][1]["text"] == "What is it?"


def test_openai_missing_api_key_variable_is_a_config_error(monkeypatch):
    monkeypatch.delenv("DAAAM_ABSENT_KEY", raising=False)
    with pytest.raises(ConfigError, match="DAAAM_ABSENT_KEY"):
        make_describer(_openai_cfg("http://127.0.0.1:9", api_key_env="DAAAM_ABSENT_KEY"))


def test_openai_retries_server_errors_then_succeeds():
    with FakeOpenAIServer() as server:
        server.fail_next = [500, 503]
        describer = make_describer(_openai_cfg(server.base_url, retries=2, concurrency=1))
        describer.backoff_s = 0.01
        assert describer.describe(_scene_items(1)) == ["described 1 image(s)"]


def test_openai_error_paths_raise_endpoint_errors():
    items = _scene_items(1)
    with FakeOpenAIServer() as server:
        describer = make_describer(_openai_cfg(server.base_url, retries=1, concurrency=1, timeout_s=0.3))
        describer.backoff_s = 0.01
        server.fail_next = [500, 500]
        with pytest.raises(EndpointError, match="HTTP 500"):
            describer.describe(items)
        server.fail_next = [404]
        with pytest.raises(EndpointError, match="refused the request: HTTP 404"):
            describer.describe(items)
        server.raw_reply = b"<html>not json</html>"
        with pytest.raises(EndpointError, match="not JSON"):
            describer.describe(items)
        server.raw_reply = b'{"choices": []}'
        with pytest.raises(EndpointError, match="choices"):
            describer.describe(items)
        server.raw_reply = None
        server.delay_s = 1.0
        with pytest.raises(EndpointError, match="no answer within 0.3 s"):
            describer.describe(items)
    unreachable = make_describer(_openai_cfg(f"http://127.0.0.1:{free_port()}", retries=1, timeout_s=1.0))
    unreachable.backoff_s = 0.01
    with pytest.raises(EndpointError, match="cannot connect"):
        unreachable.describe(items)


# ------------------------------------------------------------------ dam backend

def test_dam_backend_without_the_package_names_how_to_install(tmp_path):
    from daaam_cli.models.extras import is_available

    if is_available("dam"):
        path = os.environ.get("DAAAM_DAM_MODEL_PATH")
        if not path:
            pytest.skip("the 'dam' package is installed but DAAAM_DAM_MODEL_PATH (a local DAM checkpoint) is not set")
        texts = make_describer(DescriberConfig(backend="dam", model_path=path)).describe(_scene_items(2))
        assert len(texts) == 2
        return
    with pytest.raises(MissingExtraError, match="github.com/NVlabs/describe-anything"):
        make_describer(DescriberConfig(backend="dam", model_path=str(tmp_path)))


def test_dam_backend_code_path_with_a_stand_in_package(tmp_path, monkeypatch):
    """The calls into ``dam`` follow its public API (a stand-in module records them)."""
    import sys
    import types

    calls = []

    class StandIn:
        def __init__(self, model_path, conv_mode, prompt_mode):
            calls.append(("init", model_path, conv_mode, prompt_mode))

        def get_description(self, image_pil, mask_pil, query, streaming=False, **gen):
            assert image_pil.mode == "RGB" and mask_pil.mode == "L" and image_pil.size == mask_pil.size
            calls.append(("one", query, streaming, gen["max_new_tokens"]))
            return f" {int((np.asarray(mask_pil) > 0).sum())} px "

    fake = types.ModuleType("dam")
    fake.DescribeAnythingModel = StandIn
    fake.disable_torch_init = lambda: calls.append(("disable_torch_init",))
    monkeypatch.setitem(sys.modules, "dam", fake)
    items = _scene_items(3)
    describer = make_describer(DescriberConfig(backend="dam", model_path=str(tmp_path), max_new_tokens=12))
    assert describer.describe(items) == [f"{int(it.mask.sum())} px" for it in items]
    assert calls[0] == ("disable_torch_init",) and calls[1] == ("init", str(tmp_path), "v1", "full+focal_crop")
    assert calls[2] == ("one", "<image>\nDescribe the masked region in detail.", False, 12)

    def batched(self, requests, **gen):
        calls.append(("batch", len(requests)))
        return [f"b{len(r[0])}" for r in requests]

    StandIn.get_batch_descriptions = batched
    describer = make_describer(DescriberConfig(backend="dam", model_path=str(tmp_path)))
    assert describer.describe(items) == ["b1", "b1", "b1"] and calls[-1] == ("batch", 3)


def test_rgba_png_roundtrip():
    from PIL import Image

    from daaam_cli.models.visual_prompt import rgba_png

    item = _scene_items(1)[0]
    img = Image.open(io.BytesIO(rgba_png(item.image, item.mask)))
    arr = np.asarray(img)
    assert img.mode == "RGBA" and np.array_equal(arr[..., 3] > 0, item.mask)
    assert np.array_equal(arr[..., :3], item.image)
