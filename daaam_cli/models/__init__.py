"""Swappable models behind protocols, chosen by name in the config.

* :mod:`~daaam_cli.models.describer` — the ``Describer`` protocol, its registry
  (``attributes``, ``dam``, ``hf``, ``openai``) and the batching ``DescribeQueue``;
* :mod:`~daaam_cli.models.embedder` — text / image embedders and fragment features;
* :mod:`~daaam_cli.models.config` — ``DescriberConfig``, ``EmbedderConfig``.

Backends import their heavy libraries only when built.
"""
