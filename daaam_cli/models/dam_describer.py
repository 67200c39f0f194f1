"""NVlabs Describe Anything (DAM) as describer (``dam`` backend).

Install the user's copy of the ``dam`` package (``pip install
git+https://github.com/NVlabs/describe-anything``) and give the local checkpoint folder
(e.g. a download of ``nvidia/DAM-3B``) as ``model_path``. DAM takes the full frame plus
the mask and builds its own focal crop (prompt mode ``full+focal_crop``); the query must
start with the image token: ``"<image>\\nDescribe the masked region in detail."``.

Batches go through ``get_batch_descriptions`` when the installed ``dam`` has it (forks
with true batched inference); upstream ``dam`` describes the batch one fragment at a time
with ``get_description``. Upstream DAM moves its inputs with ``.cuda()``: it needs a GPU.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from daaam_cli.errors import ConfigError
from daaam_cli.models.config import DescriberConfig
from daaam_cli.models.describer import DescribeItem
from daaam_cli.models.extras import require

DEFAULT_QUERY = "Describe the masked region in detail."
IMAGE_TOKEN = "<image>"


class DamDescriber:
    """Describe Anything from a local checkpoint."""

    name = "dam"

    def __init__(self, model_path: str | os.PathLike[str], prompt: str | None = None, max_new_tokens: int = 96,
                 max_batch: int = 64, conv_mode: str = "v1", prompt_mode: str = "full+focal_crop",
                 temperature: float = 0.0, top_p: float = 0.5, torch_threads: int | None = 1) -> None:
        dam = require("dam", "the 'dam' describer (NVlabs Describe Anything)")
        path = os.fspath(model_path)
        if not os.path.isdir(path):
            raise ConfigError(f"describer 'dam': model_path '{path}' is not a folder; give the local DAM "
                              "checkpoint folder (e.g. a download of nvidia/DAM-3B)")
        if torch_threads:
            require("torch", "the 'dam' describer").set_num_threads(torch_threads)
        disable = getattr(dam, "disable_torch_init", None)
        if callable(disable):
            disable()
        self.model: Any = dam.DescribeAnythingModel(model_path=path, conv_mode=conv_mode, prompt_mode=prompt_mode)
        text = (prompt or DEFAULT_QUERY).strip()
        self.query = text if text.startswith(IMAGE_TOKEN) else f"{IMAGE_TOKEN}\n{text}"
        self.max_new_tokens = max_new_tokens
        self.max_batch = max_batch
        self.gen = {"temperature": temperature, "top_p": top_p, "num_beams": 1, "max_new_tokens": max_new_tokens}

    @classmethod
    def from_config(cls, cfg: DescriberConfig) -> DamDescriber:
        if not cfg.model_path:
            raise ConfigError("describer 'dam' needs describer.model_path: the local DAM checkpoint folder")
        return cls(cfg.model_path, prompt=cfg.prompt, max_new_tokens=cfg.max_new_tokens, max_batch=cfg.max_batch,
                   conv_mode=cfg.dam_conv_mode, prompt_mode=cfg.dam_prompt_mode, torch_threads=cfg.torch_threads)

    def describe(self, items: list[DescribeItem]) -> list[str]:
        if not items:
            return []
        from PIL import Image

        pairs = [(Image.fromarray(np.ascontiguousarray(it.image)),
                  Image.fromarray(np.where(it.mask, 255, 0).astype(np.uint8))) for it in items]
        batched = getattr(self.model, "get_batch_descriptions", None)
        if callable(batched):
            texts = batched([([img], [mask], self.query) for img, mask in pairs], **self.gen)
        else:
            texts = [self.model.get_description(img, mask, self.query, streaming=False, **self.gen)
                     for img, mask in pairs]
        return [str(t).strip() for t in texts]
