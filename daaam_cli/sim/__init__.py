"""``daaam sim``: synthetic RGB-D recordings (ROS 2 MCAP) with full ground truth and questions.

Modules, in pipeline order: ``config`` (SimConfig), ``scene`` (rooms, walls, furniture, small
objects; built from ``primitives`` and ``objects``), ``trajectory`` (robot tour, person walks),
``events`` (moved / removed / appearing objects), ``world`` (everything over time, per-frame
render via ``render``), ``writer`` (MCAP), ``ground_truth``, ``questions`` and ``stage`` (wiring).
Output formats: ``docs/sim_ground_truth.md``.
"""
