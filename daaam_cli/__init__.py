"""daaam: offline 4D scene graphs from RGB-D recordings (DAAAM, CVPR 2026)."""

__version__ = "0.1.0"
