"""Write small RGB-D recordings (ROS 1 bag, ROS 2 sqlite3 / MCAP bag, bare MCAP) from real frames.

Used by the source tests and ``benchmarks/bench_ingest.py``. Frames come from the shared
7-Scenes data (640×480 Kinect, JPEG colour, 16-bit mm depth, 4×4 camera-to-world poses).

The transform tree written for ``pose="tf"`` / ``"odom"``::

    map ──(tf_static: gravity alignment)──► odom ──(/tf or /odom)──► base_link
        ──(tf_static: camera mount)──► camera_color_optical_frame

``map`` is z-up (REP-103); ``odom`` is the 7-Scenes world (y roughly down). So the expected
``T_world_cam`` is ``R_map_odom @ T_7scenes``; see :attr:`WrittenBag.T_world_cam`.
For ``pose="pose_stamped"`` a ``geometry_msgs/PoseStamped`` in frame ``odom`` gives the
camera pose directly (no child frame: the source uses the camera frame).
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from daaam_cli.core.geometry import make_T, matrix_to_quat_wxyz

SEVEN_SCENES = Path(__file__).resolve().parents[2] / "shared" / "data" / "7scenes_redkitchen_tsdf"

WORLD = "map"
ODOM = "odom"
BASE = "base_link"
CAMERA = "camera_color_optical_frame"
DEPTH_CAMERA = "camera_depth_optical_frame"

RGB_TOPIC = "/camera/color/image_raw"
RGB_COMPRESSED_TOPIC = "/camera/color/image_raw/compressed"
DEPTH_TOPIC = "/camera/aligned_depth_to_color/image_raw"
DEPTH_COMPRESSED_TOPIC = "/camera/aligned_depth_to_color/image_raw/compressedDepth"
INFO_TOPIC = "/camera/color/camera_info"
INSTANCE_TOPIC = "/camera/instance/image_raw"
IMU_TOPIC = "/camera/imu"

TF_MESSAGE_MSG = "geometry_msgs/TransformStamped[] transforms\n"

# A fixed, non-trivial camera mount on the robot (base_link → optical frame).
_MOUNT_R = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # REP-103 body → optical
T_BASE_CAM = make_T(_MOUNT_R, np.array([0.12, -0.03, 0.45]))


@dataclass
class SceneFrames:
    """``n`` consecutive 7-Scenes frames, kept as the files hold them."""

    color_jpeg: list[bytes]
    depth_mm: list[np.ndarray]  # (H, W) uint16 millimetres
    T_scene_cam: np.ndarray  # (N, 4, 4) camera-to-world in the 7-Scenes world
    K: np.ndarray  # (3, 3)
    up_scene: np.ndarray  # (3,) unit up vector in the 7-Scenes world

    def __len__(self) -> int:
        return len(self.color_jpeg)

    @property
    def size(self) -> tuple[int, int]:
        h, w = self.depth_mm[0].shape
        return w, h

    def rgb(self, i: int) -> np.ndarray:
        """(H, W, 3) uint8 RGB of frame ``i`` (decoded from the JPEG)."""
        import cv2

        bgr = cv2.imdecode(np.frombuffer(self.color_jpeg[i], np.uint8), cv2.IMREAD_COLOR)
        return np.ascontiguousarray(bgr[..., ::-1])


def load_7scenes(n: int, start: int = 0, step: int = 1, root: Path = SEVEN_SCENES) -> SceneFrames:
    import cv2

    frames = root / "frames"
    jpegs, depths, poses = [], [], []
    for k in range(n):
        i = start + k * step
        stem = frames / f"frame-{i:06d}"
        jpegs.append(Path(f"{stem}.color.jpg").read_bytes())
        depth = cv2.imread(f"{stem}.depth.png", cv2.IMREAD_UNCHANGED)
        assert depth is not None and depth.dtype == np.uint16
        depths.append(depth)
        poses.append(np.loadtxt(f"{stem}.pose.txt").reshape(4, 4))
    K = np.loadtxt(root / "camera-intrinsics.txt").reshape(3, 3)
    gravity = np.loadtxt(root / "gravity-direction.txt").reshape(3)
    return SceneFrames(jpegs, depths, np.asarray(poses), K, -gravity / np.linalg.norm(gravity))


def rotation_aligning(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation matrix R with R @ a = b for unit vectors a, b (Rodrigues)."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


@dataclass
class BagSpec:
    """What to write. Encodings name the ROS encoding (or the CompressedImage format)."""

    storage: str = "ros1"  # ros1 | sqlite3 | mcap (ROS 2 bag folder) | mcap_file (bare .mcap)
    rgb: str = "rgb8"  # rgb8 | bgr8 | mono8 | jpeg | png
    depth: str = "16UC1"  # 16UC1 | 32FC1 | compressedDepth | anything else (written as that Image encoding)
    pose: str = "tf"  # tf | odom | pose_stamped | none
    camera_info: bool = True
    instance: bool = False
    rate_hz: float = 30.0
    start_ns: int = 1_700_000_000_000_000_000
    depth_offset_ns: int = 3_000_000  # depth header stamps lag colour by this much
    row_padding: int = 0  # extra bytes at the end of each raw image row (step > width * bpp)
    stamps_ns: list[int] | None = None  # override the colour header stamps
    tf_static_stamp_zero: bool = True
    pose_until: int | None = None  # write pose samples only for frames before this index
    second_rgb_topic: str | None = None  # also publish the colour images here (ambiguous auto-detection)
    imu: bool = False  # an accelerometer in the camera frame reading the reaction to true gravity


@dataclass
class WrittenBag:
    path: Path
    spec: BagSpec
    stamps_ns: np.ndarray  # colour header stamps
    T_world_cam: np.ndarray  # (N, 4, 4) expected camera-to-world in the root frame ``map``
    K: np.ndarray
    up_world: np.ndarray
    topics: dict[str, str] = field(default_factory=dict)


def _ros1_typestore():  # noqa: ANN202 - rosbags types
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    if "tf2_msgs/msg/TFMessage" not in ts.types:
        ts.register(get_types_from_msg(TF_MESSAGE_MSG, "tf2_msgs/msg/TFMessage"))
    return ts


def _ros2_typestore():  # noqa: ANN202
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


class _Msgs:
    """Builds messages for one typestore, mapping lower-case names onto its field names (K vs k)."""

    def __init__(self, ts, ros1: bool):  # noqa: ANN001
        self.ts = ts
        self.ros1 = ros1

    def make(self, msgtype: str, **kw: object) -> object:
        names = {name.lower(): name for name, _ in self.ts.fielddefs[msgtype][1]}
        return self.ts.types[msgtype](**{names[k.lower()]: v for k, v in kw.items()})

    def header(self, stamp_ns: int, frame_id: str) -> object:
        stamp = self.make("builtin_interfaces/msg/Time", sec=int(stamp_ns // 1_000_000_000),
                          nanosec=int(stamp_ns % 1_000_000_000))
        if self.ros1:
            return self.make("std_msgs/msg/Header", seq=0, stamp=stamp, frame_id=frame_id)
        return self.make("std_msgs/msg/Header", stamp=stamp, frame_id=frame_id)

    def _vec(self, msgtype: str, xyz: np.ndarray) -> object:
        return self.make(msgtype, x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))

    def _quat(self, R: np.ndarray) -> object:
        w, x, y, z = matrix_to_quat_wxyz(R)
        return self.make("geometry_msgs/msg/Quaternion", x=float(x), y=float(y), z=float(z), w=float(w))

    def transform_stamped(self, stamp_ns: int, parent: str, child: str, T: np.ndarray) -> object:
        tf = self.make("geometry_msgs/msg/Transform",
                       translation=self._vec("geometry_msgs/msg/Vector3", T[:3, 3]), rotation=self._quat(T[:3, :3]))
        return self.make("geometry_msgs/msg/TransformStamped", header=self.header(stamp_ns, parent),
                         child_frame_id=child, transform=tf)

    def pose(self, T: np.ndarray) -> object:
        return self.make("geometry_msgs/msg/Pose", position=self._vec("geometry_msgs/msg/Point", T[:3, 3]),
                         orientation=self._quat(T[:3, :3]))

    def image(self, stamp_ns: int, frame_id: str, encoding: str, arr: np.ndarray, padding: int = 0) -> object:
        arr = np.ascontiguousarray(arr)
        h, w = arr.shape[:2]
        row = arr.reshape(h, -1).view(np.uint8)
        if padding:
            row = np.concatenate([row, np.zeros((h, padding), np.uint8)], axis=1)
        return self.make("sensor_msgs/msg/Image", header=self.header(stamp_ns, frame_id), height=h, width=w,
                         encoding=encoding, is_bigendian=0, step=row.shape[1],
                         data=np.ascontiguousarray(row).reshape(-1))

    def compressed(self, stamp_ns: int, frame_id: str, fmt: str, data: bytes) -> object:
        return self.make("sensor_msgs/msg/CompressedImage", header=self.header(stamp_ns, frame_id), format=fmt,
                         data=np.frombuffer(data, np.uint8))

    def imu(self, stamp_ns: int, frame_id: str, acceleration: np.ndarray) -> object:
        v3 = "geometry_msgs/msg/Vector3"
        return self.make("sensor_msgs/msg/Imu", header=self.header(stamp_ns, frame_id),
                         orientation=self._quat(np.eye(3)), orientation_covariance=np.full(9, -1.0),
                         angular_velocity=self._vec(v3, np.zeros(3)), angular_velocity_covariance=np.zeros(9),
                         linear_acceleration=self._vec(v3, acceleration), linear_acceleration_covariance=np.zeros(9))

    def camera_info(self, stamp_ns: int, frame_id: str, K: np.ndarray, w: int, h: int) -> object:
        P = np.zeros((3, 4))
        P[:, :3] = K
        roi = self.make("sensor_msgs/msg/RegionOfInterest", x_offset=0, y_offset=0, height=0, width=0,
                        do_rectify=False)
        return self.make("sensor_msgs/msg/CameraInfo", header=self.header(stamp_ns, frame_id), height=h, width=w,
                         distortion_model="plumb_bob", d=np.zeros(5), k=K.reshape(9).astype(np.float64),
                         r=np.eye(3).reshape(9), p=P.reshape(12), binning_x=0, binning_y=0, roi=roi)


class _BagWriter:
    """One interface over rosbags' ROS 1 and ROS 2 writers."""

    def __init__(self, path: Path, storage: str):
        from rosbags.rosbag1 import Writer as Writer1
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as Writer2

        self.ros1 = storage == "ros1"
        self.ts = _ros1_typestore() if self.ros1 else _ros2_typestore()
        self.msgs = _Msgs(self.ts, self.ros1)
        if self.ros1:
            self.writer = Writer1(path)
        else:
            plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
            self.writer = Writer2(path, version=9, storage_plugin=plugin)
        self.conns: dict[str, object] = {}

    def __enter__(self) -> _BagWriter:
        self.writer.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.writer.close()

    def write(self, topic: str, msgtype: str, recv_ns: int, msg: object) -> None:
        if topic not in self.conns:
            self.conns[topic] = self.writer.add_connection(topic, msgtype, typestore=self.ts)
        data = self.ts.serialize_ros1(msg, msgtype) if self.ros1 else self.ts.serialize_cdr(msg, msgtype)
        self.writer.write(self.conns[topic], int(recv_ns), data)


def _depth_message(m: _Msgs, spec: BagSpec, stamp: int, depth_mm: np.ndarray) -> tuple[str, str, object]:
    import cv2

    if spec.depth == "16UC1":
        return DEPTH_TOPIC, "sensor_msgs/msg/Image", m.image(stamp, CAMERA, "16UC1", depth_mm, spec.row_padding)
    if spec.depth == "32FC1":
        depth_m = depth_mm.astype(np.float32) / np.float32(1000.0)
        return DEPTH_TOPIC, "sensor_msgs/msg/Image", m.image(stamp, CAMERA, "32FC1", depth_m, spec.row_padding)
    if spec.depth == "compressedDepth":
        ok, png = cv2.imencode(".png", depth_mm)
        assert ok
        header = np.array([0], np.int32).tobytes() + np.zeros(2, np.float32).tobytes()  # ConfigHeader, 12 bytes
        return (DEPTH_COMPRESSED_TOPIC, "sensor_msgs/msg/CompressedImage",
                m.compressed(stamp, CAMERA, "16UC1; compressedDepth png", header + png.tobytes()))
    # A wrong encoding on purpose: write the depth as an 8-bit 3-channel image.
    fake = np.repeat((depth_mm >> 4).astype(np.uint8)[..., None], 3, axis=2)
    return DEPTH_TOPIC, "sensor_msgs/msg/Image", m.image(stamp, CAMERA, spec.depth, fake)


def _rgb_message(m: _Msgs, spec: BagSpec, stamp: int, frames: SceneFrames, i: int) -> tuple[str, str, object]:
    import cv2

    if spec.rgb == "jpeg":
        return (RGB_COMPRESSED_TOPIC, "sensor_msgs/msg/CompressedImage",
                m.compressed(stamp, CAMERA, "rgb8; jpeg compressed bgr8", frames.color_jpeg[i]))
    rgb = frames.rgb(i)
    if spec.rgb == "png":
        ok, png = cv2.imencode(".png", rgb[..., ::-1])
        assert ok
        return (RGB_COMPRESSED_TOPIC, "sensor_msgs/msg/CompressedImage",
                m.compressed(stamp, CAMERA, "bgr8; png compressed bgr8", png.tobytes()))
    if spec.rgb == "bgr8":
        arr = rgb[..., ::-1]
    elif spec.rgb == "mono8":
        arr = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    else:
        arr = rgb
    return RGB_TOPIC, "sensor_msgs/msg/Image", m.image(stamp, CAMERA, spec.rgb, arr, spec.row_padding)


def write_bag(path: Path, frames: SceneFrames, spec: BagSpec | None = None) -> WrittenBag:
    """Write ``frames`` as a recording at ``path`` (a ``.bag`` file, a bag folder or a ``.mcap`` file)."""
    spec = spec or BagSpec()
    path = Path(path)
    n = len(frames)
    period = int(round(1e9 / spec.rate_hz))
    stamps = (np.asarray(spec.stamps_ns, np.int64) if spec.stamps_ns is not None
              else spec.start_ns + period * np.arange(n, dtype=np.int64))
    R_fix = rotation_aligning(frames.up_scene, np.array([0.0, 0.0, 1.0]))
    T_map_odom = make_T(R_fix, np.zeros(3))
    T_world_cam = np.einsum("ij,njk->nik", T_map_odom, frames.T_scene_cam)
    w, h = frames.size

    target = path
    if spec.storage == "mcap_file":
        target = path.with_name(path.name + ".tmpbag")
    topics: dict[str, str] = {}
    with _BagWriter(target, "mcap" if spec.storage == "mcap_file" else spec.storage) as bw:
        m = bw.msgs
        t0 = int(stamps[0])
        static_stamp = 0 if spec.tf_static_stamp_zero else t0
        if spec.pose != "none":
            static = [m.transform_stamped(static_stamp, WORLD, ODOM, T_map_odom)]
            if spec.pose in ("tf", "odom"):
                static.append(m.transform_stamped(static_stamp, BASE, CAMERA, T_BASE_CAM))
            bw.write("/tf_static", "tf2_msgs/msg/TFMessage", spec.start_ns,
                     m.make("tf2_msgs/msg/TFMessage", transforms=static))
        for i in range(n):
            stamp = int(stamps[i])
            # The recorder's clock: in order and 1 ms late, whatever the header stamps say.
            recv = spec.start_ns + period * i + 1_000_000
            T_odom_base = frames.T_scene_cam[i] @ np.linalg.inv(T_BASE_CAM)
            pose = spec.pose if spec.pose_until is None or i < spec.pose_until else "none"
            if pose == "tf":
                bw.write("/tf", "tf2_msgs/msg/TFMessage", recv,
                         m.make("tf2_msgs/msg/TFMessage",
                                transforms=[m.transform_stamped(stamp, ODOM, BASE, T_odom_base)]))
            elif pose == "odom":
                cov = m.make("geometry_msgs/msg/PoseWithCovariance", pose=m.pose(T_odom_base), covariance=np.zeros(36))
                zero = m._vec("geometry_msgs/msg/Vector3", np.zeros(3))
                twist = m.make("geometry_msgs/msg/TwistWithCovariance",
                               twist=m.make("geometry_msgs/msg/Twist", linear=zero, angular=zero),
                               covariance=np.zeros(36))
                bw.write("/odom", "nav_msgs/msg/Odometry", recv,
                         m.make("nav_msgs/msg/Odometry", header=m.header(stamp, ODOM), child_frame_id=BASE,
                                pose=cov, twist=twist))
            elif pose == "pose_stamped":
                bw.write("/camera_pose", "geometry_msgs/msg/PoseStamped", recv,
                         m.make("geometry_msgs/msg/PoseStamped", header=m.header(stamp, ODOM),
                                pose=m.pose(frames.T_scene_cam[i])))
            if spec.imu:
                g_cam = frames.T_scene_cam[i][:3, :3].T @ (-frames.up_scene)
                bw.write(IMU_TOPIC, "sensor_msgs/msg/Imu", recv, m.imu(stamp, CAMERA, -9.81 * g_cam))
            if spec.camera_info:
                bw.write(INFO_TOPIC, "sensor_msgs/msg/CameraInfo", recv,
                         m.camera_info(stamp, CAMERA, frames.K, w, h))
            topic, msgtype, msg = _rgb_message(m, spec, stamp, frames, i)
            topics["rgb"] = topic
            bw.write(topic, msgtype, recv + 1000, msg)
            if spec.second_rgb_topic:
                bw.write(spec.second_rgb_topic, msgtype, recv + 1500, msg)
            dstamp = stamp + spec.depth_offset_ns
            topic, msgtype, msg = _depth_message(m, spec, dstamp, frames.depth_mm[i])
            topics["depth"] = topic
            bw.write(topic, msgtype, recv + max(0, spec.depth_offset_ns) + 2000, msg)
            if spec.instance:
                ids = (frames.depth_mm[i] // 500).astype(np.uint16)  # a deterministic label image
                bw.write(INSTANCE_TOPIC, "sensor_msgs/msg/Image", recv + 3000,
                         m.image(stamp, CAMERA, "16UC1", ids))
                topics["instance"] = INSTANCE_TOPIC
    if spec.storage == "mcap_file":
        inner = next(target.glob("*.mcap"))
        shutil.move(inner, path)
        shutil.rmtree(target)
    return WrittenBag(path, spec, stamps, T_world_cam, frames.K, np.array([0.0, 0.0, 1.0]), topics)


def bag_name(storage: str, stem: str = "rec") -> str:
    """File or folder name for a recording of the given storage kind."""
    return {"ros1": f"{stem}.bag", "mcap_file": f"{stem}.mcap"}.get(storage, stem)


def write_trajectory_bag(path: Path, storage: str, stamps_ns: np.ndarray, T_parent_child: np.ndarray,
                         kind: str = "tf", parent: str = "world", child: str = "kinect") -> Path:
    """A pose-only recording: ``T_parent_child`` (N, 4, 4) as /tf, Odometry (/odom) or PoseStamped (/pose)."""
    path = Path(path)
    target = path.with_name(path.name + ".tmpbag") if storage == "mcap_file" else path
    with _BagWriter(target, "mcap" if storage == "mcap_file" else storage) as bw:
        m = bw.msgs
        for stamp, T in zip(np.asarray(stamps_ns, np.int64), T_parent_child, strict=True):
            stamp = int(stamp)
            if kind == "tf":
                bw.write("/tf", "tf2_msgs/msg/TFMessage", stamp,
                         m.make("tf2_msgs/msg/TFMessage", transforms=[m.transform_stamped(stamp, parent, child, T)]))
            elif kind == "odom":
                cov = m.make("geometry_msgs/msg/PoseWithCovariance", pose=m.pose(T), covariance=np.zeros(36))
                zero = m._vec("geometry_msgs/msg/Vector3", np.zeros(3))
                twist = m.make("geometry_msgs/msg/TwistWithCovariance",
                               twist=m.make("geometry_msgs/msg/Twist", linear=zero, angular=zero),
                               covariance=np.zeros(36))
                bw.write("/odom", "nav_msgs/msg/Odometry", stamp,
                         m.make("nav_msgs/msg/Odometry", header=m.header(stamp, parent), child_frame_id=child,
                                pose=cov, twist=twist))
            else:
                bw.write("/pose", "geometry_msgs/msg/PoseStamped", stamp,
                         m.make("geometry_msgs/msg/PoseStamped", header=m.header(stamp, parent), pose=m.pose(T)))
    if storage == "mcap_file":
        shutil.move(next(target.glob("*.mcap")), path)
        shutil.rmtree(target)
    return path


def read_tum(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """A TUM trajectory file (``t tx ty tz qx qy qz qw``) as (stamps_ns (N,), T (N, 4, 4))."""
    from daaam_cli.core.geometry import T_from_pose

    data = np.loadtxt(path, comments="#")
    stamps = np.round(data[:, 0] * 1e9).astype(np.int64)
    T = np.stack([T_from_pose(row[1:4], np.array([row[7], row[4], row[5], row[6]])) for row in data])
    return stamps, T
