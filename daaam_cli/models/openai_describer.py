"""An OpenAI-compatible vision chat endpoint as describer (``openai`` backend).

One ``POST {base_url}/chat/completions`` per fragment, a few in flight at once (servers
such as vLLM or DAM's own ``dam_server.py`` batch concurrent requests). The image travels
as a base64 PNG data URL: in ``rgba`` mode the full frame with the mask as alpha channel
(DAM's server crops around the alpha itself); in ``highlight`` mode an RGB focal crop with
the mask outlined, for generic vision-language models that drop the alpha channel.

Standard library only (``urllib``). Connection errors, timeouts and HTTP 5xx / 429 are
retried with exponential backoff; what still fails becomes an :class:`EndpointError` that
names the URL and the cause.
"""

from __future__ import annotations

import base64
import json
import os
import time
import urllib.error
import urllib.request
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from daaam_cli.errors import ConfigError, EndpointError
from daaam_cli.models.config import DescriberConfig, EndpointConfig
from daaam_cli.models.describer import DescribeItem
from daaam_cli.models.visual_prompt import focal_prompt_image, rgb_png, rgba_png

DEFAULT_PROMPT = "Describe the masked region in detail."
"""DAM's own instruction (its server prepends the image token)."""

RETRY_STATUS = frozenset({408, 425, 429, 500, 502, 503, 504})


def _data_url(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def chat_completion(url: str, payload: dict[str, Any], api_key: str | None = None, timeout_s: float = 60.0,
                    retries: int = 2, backoff_s: float = 0.5) -> dict[str, Any]:
    """POST ``payload`` as JSON to ``url`` and return the decoded JSON answer.

    Retries connection failures, timeouts and HTTP 408/425/429/5xx up to ``retries`` times
    (waiting ``backoff_s · 2^k``); raises :class:`EndpointError` when it still fails, on
    other HTTP errors, and when the answer is not JSON.
    """
    body = json.dumps(payload).encode("utf-8")
    headers = {"Content-Type": "application/json", "Accept": "application/json"}
    if api_key:
        headers["Authorization"] = f"Bearer {api_key}"
    last = ""
    for attempt in range(retries + 1):
        if attempt:
            time.sleep(backoff_s * 2 ** (attempt - 1))
        request = urllib.request.Request(url, data=body, headers=headers, method="POST")
        try:
            with urllib.request.urlopen(request, timeout=timeout_s) as response:
                raw = response.read()
        except urllib.error.HTTPError as exc:
            detail = exc.read()[:300].decode("utf-8", "replace").strip()
            last = f"HTTP {exc.code} {exc.reason}" + (f": {detail}" if detail else "")
            if exc.code in RETRY_STATUS:
                continue
            raise EndpointError(f"endpoint '{url}' refused the request: {last}") from None
        except TimeoutError:
            last = f"no answer within {timeout_s:g} s"
            continue
        except urllib.error.URLError as exc:
            reason = exc.reason
            if isinstance(reason, TimeoutError):
                last = f"no answer within {timeout_s:g} s"
            else:
                last = f"cannot connect ({reason})"
            continue
        except (ConnectionError, OSError) as exc:
            last = f"connection failed ({exc})"
            continue
        try:
            return json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError):
            snippet = raw[:120].decode("utf-8", "replace")
            raise EndpointError(f"endpoint '{url}' answered something that is not JSON: {snippet!r}") from None
    raise EndpointError(f"endpoint '{url}' failed after {retries + 1} attempt(s): {last}; "
                        "is the server running, and is base_url right?")


def completion_text(answer: dict[str, Any], url: str = "") -> str:
    """The assistant text of a chat.completion answer (string or list-of-parts content)."""
    try:
        content = answer["choices"][0]["message"]["content"]
    except (KeyError, IndexError, TypeError):
        raise EndpointError(f"endpoint '{url}' answered JSON without choices[0].message.content: "
                            f"{json.dumps(answer)[:200]}") from None
    if isinstance(content, list):
        content = "".join(p.get("text", "") for p in content if isinstance(p, dict))
    if not isinstance(content, str):
        raise EndpointError(f"endpoint '{url}': message content is {type(content).__name__}, expected text")
    return content.strip()


class OpenAIDescriber:
    """Describes fragments through an OpenAI-compatible ``/chat/completions`` vision endpoint."""

    name = "openai"

    def __init__(self, endpoint: EndpointConfig | None = None, prompt: str | None = None,
                 max_new_tokens: int = 96, max_batch: int = 64, timeout_s: float = 120.0, retries: int = 2,
                 backoff_s: float = 0.5) -> None:
        self.endpoint = endpoint or EndpointConfig()
        if self.endpoint.image_mode not in ("rgba", "highlight"):
            raise ConfigError(f"describer 'openai': endpoint.image_mode '{self.endpoint.image_mode}' is not one "
                              "of 'rgba', 'highlight'")
        self.url = self.endpoint.base_url.rstrip("/") + "/chat/completions"
        self.prompt = prompt or DEFAULT_PROMPT
        self.max_new_tokens = max_new_tokens
        self.max_batch = max_batch
        self.timeout_s = timeout_s
        self.retries = retries
        self.backoff_s = backoff_s
        self.api_key: str | None = None
        if self.endpoint.api_key_env:
            self.api_key = os.environ.get(self.endpoint.api_key_env)
            if not self.api_key:
                raise ConfigError(f"describer 'openai': environment variable '{self.endpoint.api_key_env}' "
                                  "(endpoint.api_key_env) is not set")

    @classmethod
    def from_config(cls, cfg: DescriberConfig) -> OpenAIDescriber:
        return cls(cfg.endpoint, prompt=cfg.prompt, max_new_tokens=cfg.max_new_tokens, max_batch=cfg.max_batch,
                   timeout_s=cfg.timeout_s, retries=cfg.retries)

    def request(self, item: DescribeItem) -> dict[str, Any]:
        """The chat-completion request body for one fragment."""
        if self.endpoint.image_mode == "rgba":
            png = rgba_png(item.image, item.mask)
        else:
            png = rgb_png(focal_prompt_image(item.image, item.mask))
        return {
            "model": self.endpoint.model,
            "messages": [{"role": "user", "content": [
                {"type": "image_url", "image_url": {"url": _data_url(png)}},
                {"type": "text", "text": self.prompt},
            ]}],
            "max_tokens": self.max_new_tokens,
            "temperature": self.endpoint.temperature,
            "stream": False,
        }

    def _one(self, item: DescribeItem) -> str:
        answer = chat_completion(self.url, self.request(item), api_key=self.api_key, timeout_s=self.timeout_s,
                                 retries=self.retries, backoff_s=self.backoff_s)
        return completion_text(answer, self.url)

    def describe(self, items: list[DescribeItem]) -> list[str]:
        if not items:
            return []
        workers = max(1, min(self.endpoint.concurrency, len(items)))
        if workers == 1:
            return [self._one(it) for it in items]
        with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="daaam-openai") as pool:
            return list(pool.map(self._one, items))
