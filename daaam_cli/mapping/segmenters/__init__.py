"""Segmenter backends, registered by name in :data:`daaam_cli.mapping.segment.SEGMENTERS`."""
