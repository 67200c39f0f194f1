"""A local transformers vision-language model as describer (``hf`` backend).

Any image-text-to-text model that ``AutoProcessor`` and ``AutoModelForImageTextToText``
(``AutoModelForVision2Seq`` in older transformers) load from a folder: LLaVA, Idefics,
PaliGemma, Qwen2-VL, SmolVLM, ... The model sees the highlighted focal crop of the fragment
(the mask outlined, the rest dimmed) with the instruction, and generates greedily in
batches, left-padded for decoder-only models.

The PIL image processors are used (``backend="pil"`` / ``use_fast=False``): transformers'
fast processors need torchvision, which may be absent.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from daaam_cli.errors import ConfigError
from daaam_cli.models.config import DescriberConfig
from daaam_cli.models.describer import DescribeItem
from daaam_cli.models.extras import require
from daaam_cli.models.visual_prompt import focal_prompt_image

DEFAULT_PROMPT = (
    "The object outlined in green is the region of interest; the rest of the image is dimmed. "
    "Describe that object in one sentence: what it is, its colour, material and shape."
)


def _pil_processor_kwargs(transformers: Any) -> dict[str, Any]:
    major = int(str(transformers.__version__).split(".")[0])
    return {"backend": "pil"} if major >= 5 else {"use_fast": False}


def _auto_model_class(transformers: Any) -> Any:
    for name in ("AutoModelForImageTextToText", "AutoModelForVision2Seq"):
        cls = getattr(transformers, name, None)
        if cls is not None:
            return cls
    raise ConfigError(f"transformers {transformers.__version__} has neither AutoModelForImageTextToText "
                      "nor AutoModelForVision2Seq; install transformers>=4.45")


class HFDescriber:
    """Batched greedy captioning with a local transformers vision-language model."""

    name = "hf"

    def __init__(self, model_path: str | os.PathLike[str], prompt: str | None = None, max_new_tokens: int = 96,
                 max_batch: int = 64, device: str = "cpu", torch_threads: int | None = 1,
                 context: float = 1.0) -> None:
        path = os.fspath(model_path)
        if not os.path.isdir(path):
            raise ConfigError(f"describer 'hf': model_path '{path}' is not a folder; give the local folder "
                              "of a transformers vision-language model (nothing is downloaded)")
        transformers = require("transformers", "the 'hf' describer")
        torch = require("torch", "the 'hf' describer")
        if torch_threads:
            torch.set_num_threads(torch_threads)
        transformers.utils.logging.disable_progress_bar()
        self._torch = torch
        self.model_path = path
        self.prompt = prompt or DEFAULT_PROMPT
        self.max_new_tokens = max_new_tokens
        self.max_batch = max_batch
        self.context = context
        try:
            self.processor = transformers.AutoProcessor.from_pretrained(
                path, local_files_only=True, **_pil_processor_kwargs(transformers))
            self.model = _auto_model_class(transformers).from_pretrained(path, local_files_only=True)
        except (OSError, ValueError, KeyError) as exc:
            raise ConfigError(f"describer 'hf': cannot load a vision-language model from '{path}': {exc}") from None
        self.model.to(device).eval()
        self.device = device
        self.tokenizer = getattr(self.processor, "tokenizer", None)
        self.decoder_only = not bool(getattr(self.model.config, "is_encoder_decoder", False))
        if self.tokenizer is not None:
            if self.decoder_only:
                self.tokenizer.padding_side = "left"
            if self.tokenizer.pad_token is None and self.tokenizer.eos_token is not None:
                self.tokenizer.pad_token = self.tokenizer.eos_token
        self._text = self._build_prompt_text()

    @classmethod
    def from_config(cls, cfg: DescriberConfig) -> HFDescriber:
        if not cfg.model_path:
            raise ConfigError("describer 'hf' needs describer.model_path: the local folder of a "
                              "transformers vision-language model")
        return cls(cfg.model_path, prompt=cfg.prompt, max_new_tokens=cfg.max_new_tokens, max_batch=cfg.max_batch,
                   device=cfg.device, torch_threads=cfg.torch_threads)

    def _build_prompt_text(self) -> str:
        """The model's prompt for one image: its chat template if it has one, else '<image>\\n{prompt}'."""
        messages = [{"role": "user", "content": [{"type": "image"}, {"type": "text", "text": self.prompt}]}]
        has_template = bool(getattr(self.processor, "chat_template", None)) or bool(
            getattr(self.tokenizer, "chat_template", None))
        if has_template:
            try:
                return str(self.processor.apply_chat_template(messages, add_generation_prompt=True, tokenize=False))
            except (ValueError, TypeError, AttributeError, KeyError):
                pass
        image_token = getattr(self.processor, "image_token", None) or "<image>"
        return f"{image_token}\n{self.prompt}"

    def prompt_images(self, items: list[DescribeItem]) -> list[np.ndarray]:
        """The highlighted focal crops the model sees."""
        return [focal_prompt_image(it.image, it.mask, context=self.context) for it in items]

    def describe(self, items: list[DescribeItem]) -> list[str]:
        if not items:
            return []
        from PIL import Image

        torch = self._torch
        images = [Image.fromarray(np.ascontiguousarray(a)) for a in self.prompt_images(items)]
        inputs = self.processor(images=images, text=[self._text] * len(images), padding=True, return_tensors="pt")
        inputs = inputs.to(self.device)
        gen_kwargs: dict[str, Any] = {"max_new_tokens": self.max_new_tokens, "do_sample": False}
        if self.tokenizer is not None and self.tokenizer.pad_token_id is not None:
            gen_kwargs["pad_token_id"] = self.tokenizer.pad_token_id
        with torch.inference_mode():
            out = self.model.generate(**inputs, **gen_kwargs)
        if self.decoder_only:
            out = out[:, inputs["input_ids"].shape[1]:]
        decode = self.processor.batch_decode if hasattr(self.processor, "batch_decode") else self.tokenizer.batch_decode
        return [t.strip() for t in decode(out, skip_special_tokens=True)]
