"""Dataset-folder sources: TUM RGB-D, 7-Scenes / 3DMatch, Replica / NICE-SLAM, ICL-NUIM / Open3D.

Every opener lists the folder, reads intrinsics and poses, and returns a source whose
:meth:`~daaam_cli.sources.folders.source.FolderSource.frames` reads one colour and one depth
file per frame and yields their bytes as they are (JPEG/PNG are never re-encoded). Each
file's header is checked without decoding it: a depth image must be a 16-bit single-channel
PNG, and colour and depth must have the size the intrinsics give.

Layouts (``path`` may be the folder named, or its parent when it holds exactly one such folder):

- ``tum``: ``rgb.txt``, ``depth.txt`` (``stamp path`` lines), ``groundtruth.txt``
  (``stamp tx ty tz qx qy qz qw``, camera-to-world). Colour and depth are paired within
  ``sync_tolerance_s``; poses are interpolated (slerp) to the colour stamp within
  ``pose_tolerance_s``. Depth PNG16 in 1/5000 m.
- ``7scenes``: ``frame-NNNNNN.color.{jpg,png}``, ``frame-NNNNNN.depth.png`` (mm),
  ``frame-NNNNNN.pose.txt`` (4x4 camera-to-world), ``camera-intrinsics.txt`` (3x3 K) and
  optionally ``gravity-direction.txt`` in the folder or its parent. No stamps: frame number /
  ``folder_rate_hz``.
- ``replica``: ``results/frameNNNNNN.jpg``, ``results/depthNNNNNN.png``, ``traj.txt`` (line i:
  row-major 4x4 camera-to-world of frame i), ``cam_params.json`` (folder or parent) with the
  depth ``scale`` (default 6553.5 units per metre).
- ``icl``: ``image/`` | ``rgb/`` | ``color/``, ``depth/`` (mm), a Redwood/Open3D trajectory
  ``.log`` (blocks of ``"i j k"`` + 4x4 camera-to-world, block k = frame k), optional
  ``rgbd.match`` pairing, an Open3D intrinsics JSON (folder or parent) or the PrimeSense
  default fx = fy = 525, cx = 319.5, cy = 239.5 for 640x480.

The modules: :mod:`~daaam_cli.sources.folders.files` (image headers and text readers),
:mod:`~daaam_cli.sources.folders.detection` (layout detection),
:mod:`~daaam_cli.sources.folders.source` (:class:`~daaam_cli.sources.folders.source.FolderSource`)
and one opener per layout: :mod:`~daaam_cli.sources.folders.tum`,
:mod:`~daaam_cli.sources.folders.seven_scenes`, :mod:`~daaam_cli.sources.folders.replica`,
:mod:`~daaam_cli.sources.folders.icl`. This package re-exports their public names.
"""

from daaam_cli.sources.folders.detection import ICL_COLOUR_DIRS, detect_folder_format
from daaam_cli.sources.folders.files import (
    MM_DEPTH_UNIT_M,
    colour_encoding_and_size,
    depth_png_size,
    jpeg_size,
    png_header,
    read_intrinsics_file,
    read_K_file,
    read_matrix4_file,
    seconds_to_ns,
)
from daaam_cli.sources.folders.icl import ICL_DEFAULT_INTRINSICS, ICL_INTRINSICS_FILES, open_icl, read_redwood_log
from daaam_cli.sources.folders.replica import REPLICA_DEPTH_SCALE, REPLICA_INTRINSICS, open_replica, read_matrix_lines
from daaam_cli.sources.folders.seven_scenes import (
    SEVEN_SCENES_GRAVITY,
    SEVEN_SCENES_INTRINSICS,
    open_7scenes,
    read_gravity,
)
from daaam_cli.sources.folders.source import FolderSource
from daaam_cli.sources.folders.tum import (
    TUM_DEPTH_UNIT_M,
    TUM_INTRINSICS,
    TUM_INTRINSICS_FILES,
    open_tum,
    read_tum_trajectory,
    tum_platform,
)

__all__ = [
    "FolderSource",
    "ICL_COLOUR_DIRS",
    "ICL_DEFAULT_INTRINSICS",
    "ICL_INTRINSICS_FILES",
    "MM_DEPTH_UNIT_M",
    "REPLICA_DEPTH_SCALE",
    "REPLICA_INTRINSICS",
    "SEVEN_SCENES_GRAVITY",
    "SEVEN_SCENES_INTRINSICS",
    "TUM_DEPTH_UNIT_M",
    "TUM_INTRINSICS",
    "TUM_INTRINSICS_FILES",
    "colour_encoding_and_size",
    "depth_png_size",
    "detect_folder_format",
    "jpeg_size",
    "open_7scenes",
    "open_icl",
    "open_replica",
    "open_tum",
    "png_header",
    "read_K_file",
    "read_gravity",
    "read_intrinsics_file",
    "read_matrix4_file",
    "read_matrix_lines",
    "read_redwood_log",
    "read_tum_trajectory",
    "seconds_to_ns",
    "tum_platform",
]
