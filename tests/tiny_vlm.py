"""A tiny randomly initialised LLaVA-style vision-language model, built in code (no download).

``build_tiny_llava(folder)`` trains a word-level tokenizer on a few sentences, builds a
LLaVA config with a 2-layer CLIP vision tower and a 2-layer Llama (hidden size 32), a PIL
image processor and a chat template, and saves model + processor with ``save_pretrained``
so that they load back by path like any local model. Used by the describer tests and by
``benchmarks/bench_describe.py``.
"""

from __future__ import annotations

from pathlib import Path

CHAT_TEMPLATE = (
    "{% for m in messages %}{{ m['role'].upper() }} : "
    "{% for c in m['content'] %}{% if c['type'] == 'image' %}<image> {% else %}{{ c['text'] }} {% endif %}"
    "{% endfor %}{% endfor %}{% if add_generation_prompt %}ASSISTANT :{% endif %}"
)

SENTENCES = [
    "a red chair standing on the floor near the table",
    "a blue mug on the table next to a green bottle",
    "the object outlined in green is the region of interest the rest of the image is dimmed",
    "describe that object in one sentence what it is its colour material and shape",
    "a white wooden shelf with books a black monitor a yellow lamp a brown box",
    "USER : ASSISTANT : . , ;",
]


def build_tiny_llava(folder: str | Path, seed: int = 0, image_size: int = 32, patch_size: int = 8,
                     with_chat_template: bool = True) -> Path:
    """Save a tiny random LLaVA (model + processor) into ``folder``; returns the folder."""
    import torch
    from tokenizers import Tokenizer, models, pre_tokenizers, trainers
    from transformers import (
        CLIPVisionConfig,
        LlamaConfig,
        LlavaConfig,
        LlavaForConditionalGeneration,
        LlavaProcessor,
        PreTrainedTokenizerFast,
    )

    try:
        from transformers.models.llava.image_processing_pil_llava import LlavaImageProcessorPil as ImageProcessor
    except ImportError:  # transformers 4.x: the slow processor is the PIL one
        from transformers import CLIPImageProcessor as ImageProcessor

    from transformers.utils import logging as hf_logging

    hf_logging.disable_progress_bar()
    folder = Path(folder)
    tok = Tokenizer(models.WordLevel(unk_token="<unk>"))
    tok.pre_tokenizer = pre_tokenizers.Whitespace()
    tok.train_from_iterator(SENTENCES, trainers.WordLevelTrainer(
        special_tokens=["<pad>", "<unk>", "<s>", "</s>", "<image>"]))
    tokenizer = PreTrainedTokenizerFast(tokenizer_object=tok, pad_token="<pad>", unk_token="<unk>",
                                        bos_token="<s>", eos_token="</s>",
                                        extra_special_tokens={"image_token": "<image>"})
    image_token_id = tokenizer.convert_tokens_to_ids("<image>")
    vision = CLIPVisionConfig(hidden_size=32, intermediate_size=64, num_hidden_layers=2, num_attention_heads=2,
                              image_size=image_size, patch_size=patch_size, projection_dim=32)
    text = LlamaConfig(vocab_size=len(tokenizer), hidden_size=32, intermediate_size=64, num_hidden_layers=2,
                       num_attention_heads=2, num_key_value_heads=2, max_position_embeddings=512,
                       pad_token_id=tokenizer.pad_token_id, bos_token_id=tokenizer.bos_token_id,
                       eos_token_id=tokenizer.eos_token_id)
    config = LlavaConfig(vision_config=vision, text_config=text, image_token_id=image_token_id,
                         vision_feature_layer=-1, vision_feature_select_strategy="default")
    torch.manual_seed(seed)
    model = LlavaForConditionalGeneration(config).eval()
    image_processor = ImageProcessor(size={"shortest_edge": image_size},
                                     crop_size={"height": image_size, "width": image_size})
    processor = LlavaProcessor(image_processor=image_processor, tokenizer=tokenizer, patch_size=patch_size,
                               vision_feature_select_strategy="default", num_additional_image_tokens=1,
                               chat_template=CHAT_TEMPLATE if with_chat_template else None)
    model.save_pretrained(folder)
    processor.save_pretrained(folder)
    return folder
