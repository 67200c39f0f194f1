"""Configuration of the query agent (``daaam query``, ``daaam eval run``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from daaam_cli.core.config_fields import doc


@dataclass
class QueryConfig:
    """The OpenAI-compatible chat endpoint the tool-calling agent talks to, and the tools' defaults."""

    base_url: str | None = field(default=None, metadata=doc(
        "Base URL of an OpenAI-compatible chat-completions server; requests go to {base_url}/chat/completions "
        "(e.g. https://api.openai.com/v1, http://127.0.0.1:8080/v1 for llama.cpp, http://127.0.0.1:11434/v1 for "
        "Ollama). None: $DAAAM_LLM_BASE_URL."))
    model: str | None = field(default=None, metadata=doc(
        "Model name sent with each request. None: $DAAAM_LLM_MODEL, else 'gpt-5-mini' (the paper's agent)."))
    api_key_env: str | None = field(default="OPENAI_API_KEY", metadata=doc(
        "Environment variable holding the API key (sent as a Bearer token when set; local servers need none)."))
    timeout_s: float = field(default=120.0, metadata=doc("Timeout of one chat request, seconds."))
    max_retries: int = field(default=3, metadata=doc(
        "Retries of a failed request (connection error, timeout, HTTP 429 or 5xx) with exponential backoff."))
    backoff_s: float = field(default=1.0, metadata=doc(
        "First retry delay, seconds; doubled after each further failure."))
    max_steps: int = field(default=12, metadata=doc(
        "Model turns per question; the last turn must call the 'answer' tool."))
    temperature: float | None = field(default=None, metadata=doc(
        "Sampling temperature sent with each request. None: not sent (some models accept only their default)."))
    max_tokens: int | None = field(default=None, metadata=doc("Completion token limit per turn. None: not sent."))
    top_k: int = field(default=10, metadata=doc("Results of semantic_search / objects_in_region (paper: N = 10)."))
    radius_m: float = field(default=2.0, metadata=doc("Default radius of fragments_in_radius, metres."))
    trajectory_poses: int = field(default=10, metadata=doc("Poses returned by agent_trajectory (paper: N = 10)."))
