"""The ROS bag / MCAP source: :class:`RosbagSource` chooses the topics and reads the transforms and
the first CameraInfo (pass 1), then streams images in a reader thread (:func:`_prefetched`), pairs
them and poses them (pass 2); :func:`open_rosbag` and :func:`open_mcap` are the registered factories.
"""

from __future__ import annotations

import contextlib
import queue
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.artifacts.frames import EncodedFrame
from daaam_cli.core.types import CameraIntrinsics
from daaam_cli.errors import InputError
from daaam_cli.sources.base import SourceInfo, SourceStats
from daaam_cli.sources.rosbag.bag import _Bag
from daaam_cli.sources.rosbag.imu import imu_gravity
from daaam_cli.sources.rosbag.messages import (
    _NS,
    CAMERA_INFO,
    DEPTH_ENCODINGS,
    IMAGE,
    IMAGE_TYPES,
    POSE_TYPES,
    TF_MESSAGE,
    _CameraInfos,
    _Decoder,
    _norm_type,
    _stamp_ns,
    parse_image_message,
)
from daaam_cli.sources.rosbag.pairing import StreamPairer, _NearestBuffer
from daaam_cli.sources.rosbag.topics import TopicInfo, _is_colour, _is_depth, _is_instance, _namespace, _Topics
from daaam_cli.sources.rosbag.transforms import read_transforms_from
from daaam_cli.sources.tf_tree import normalize_frame

PREFETCH_FRAMES = 8  # frames read ahead of the consumer, at least (see RosbagSource.frames)


# -- the source ------------------------------------------------------------------------------

def _is_rep103_world(frame: str, camera_frame: str) -> bool:
    # REP-103: ROS body and world frames are x forward, y left, z up; only optical frames
    # (suffix ``_optical_frame``) are z forward. A ROS world frame is therefore z-up.
    return frame != camera_frame and "optical" not in frame.lower()



class RosbagSource:
    """A ROS bag or MCAP file as a :class:`~daaam_cli.sources.base.Source`."""

    def __init__(self, path: Path, cfg: Any, format_name: str):
        self.path = Path(path)
        self.cfg = cfg
        self.stats = SourceStats()
        self._decoder = _Decoder(self.path, cfg.depth_scale)
        # The reader stays open for pass 2: opening builds the bag's typestore and compiles
        # its deserialisers, which costs as much as reading the small topics.
        bag = _Bag(self.path).__enter__()
        self._open_bag: _Bag | None = bag
        try:
            topics = _Topics(self.path, bag)
            self._select(topics)
            self.tree = read_transforms_from(bag, topics, cfg.pose_topic, self.camera_frame)
            self._infos = self._read_camera_info(bag, topics)
            self.stats.notes.extend(self.tree.notes)
            self.world_frame = self._choose_world_or_estimate(topics)
            gravity = (imu_gravity(bag, topics, self.camera_frame, self.tree, self.stats.notes)
                       if self.world_frame is None else None)
        except BaseException:
            self.close()
            raise
        streams = {"rgb": self.rgb.topic, "depth": self.depth.topic, "camera_info": self.info_topic}
        if self.instance is not None:
            streams["instance"] = self.instance.topic
        tf_topics = [t.topic for t in topics.of_type(TF_MESSAGE)]
        if tf_topics:
            streams["tf"] = ", ".join(sorted(tf_topics))
        up = None
        if self.world_frame is not None:
            pose_sources = [x for x in self.tree.chain_sources(self.world_frame, self.camera_frame)
                            if x not in tf_topics]
            if pose_sources:
                streams["pose"] = ", ".join(pose_sources)
            self.stats.notes.append(
                f"camera pose chain: {' → '.join(self.tree.chain_frames(self.world_frame, self.camera_frame))}")
            if _is_rep103_world(self.world_frame, self.camera_frame):
                up = [0.0, 0.0, 1.0]
            else:
                self.stats.notes.append(f"world frame '{self.world_frame}' is an optical/camera frame: up unknown")
        if gravity is not None:
            streams["imu"] = gravity[1]
        self.info = SourceInfo(self.path, format_name, streams, self.world_frame, self.camera_frame, up,
                               has_poses=self.world_frame is not None,
                               gravity_cam=None if gravity is None else gravity[0])

    def close(self) -> None:
        """Close the reader kept open after pass 1 (``frames()`` closes it when done)."""
        if self._open_bag is not None:
            self._open_bag.__exit__(None, None, None)
            self._open_bag = None

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()

    # -- pass 1 -----------------------------------------------------------------------------

    def _select(self, topics: _Topics) -> None:
        cfg = self.cfg
        images = topics.of_type(*IMAGE_TYPES)
        if cfg.rgb_topic:
            self.rgb = topics.explicit(cfg.rgb_topic, "--rgb-topic", IMAGE_TYPES)
        else:
            self.rgb = topics.choose("colour", "--rgb-topic", [t for t in images if _is_colour(t)], [
                lambda t: any(w in t.topic.lower() for w in ("color", "colour", "rgb")),
                lambda t: t.msgtype == IMAGE,
            ])
        if cfg.depth_topic:
            self.depth = topics.explicit(cfg.depth_topic, "--depth-topic", IMAGE_TYPES)
        else:
            self.depth = topics.choose("depth", "--depth-topic", [
                t for t in images if _is_depth(t) and not _is_instance(t) and t.topic != self.rgb.topic], [
                lambda t: "aligned" in t.topic.lower() or (bool(t.frame_id) and t.frame_id == self.rgb.frame_id),
                lambda t: t.msgtype == IMAGE,
            ])
        if self.depth.topic == self.rgb.topic:
            raise InputError(f"'{self.path}': colour and depth are the same topic '{self.rgb.topic}'")
        self.instance: TopicInfo | None = None
        if cfg.instance_topic:
            self.instance = topics.explicit(cfg.instance_topic, "--set ingest.instance_topic=", IMAGE_TYPES)
        else:
            found = [t for t in images if _is_instance(t) and t.topic not in (self.rgb.topic, self.depth.topic)]
            if len(found) == 1:
                self.instance = found[0]
            elif len(found) > 1:
                self.stats.notes.append("several instance topics (" + ", ".join(t.topic for t in found)
                                        + "); none used, set ingest.instance_topic")
        if self.depth.msgtype == IMAGE and self.depth.encoding and self.depth.encoding not in DEPTH_ENCODINGS:
            raise InputError(f"'{self.path}': depth topic '{self.depth.topic}' has encoding '{self.depth.encoding}', "
                             "expected 16UC1 (mm), 32FC1 (m) or mono16; pass --depth-topic with the depth image topic")
        if self.depth.frame_id and self.rgb.frame_id and self.depth.frame_id != self.rgb.frame_id:
            self.stats.notes.append(f"depth images are in frame '{self.depth.frame_id}', colour in "
                                    f"'{self.rgb.frame_id}': assumed registered to the colour camera")
        cam = cfg.camera_frame or self.rgb.frame_id
        if not cam:
            raise InputError(f"'{self.path}': the colour images on '{self.rgb.topic}' carry no frame_id; "
                             "pass --camera-frame FRAME")
        self.camera_frame = normalize_frame(cam)
        infos = topics.of_type(CAMERA_INFO)
        if cfg.camera_info_topic:
            self.info_topic = topics.explicit(cfg.camera_info_topic, "--camera-info-topic", (CAMERA_INFO,)).topic
        elif not infos:
            raise InputError(f"'{self.path}' has no sensor_msgs/CameraInfo topic, so the intrinsics are unknown; "
                             f"topics: {topics.available()}")
        else:
            ns = _namespace(self.rgb.topic)
            same = [t for t in infos if _namespace(t.topic) == ns]
            if len(same) == 1 or len(infos) == 1:
                self.info_topic = (same or infos)[0].topic
            else:
                def common(t: TopicInfo) -> int:
                    n = 0
                    for a, b in zip(ns.split("/"), _namespace(t.topic).split("/"), strict=False):
                        if a != b:
                            break
                        n += 1
                    return n

                best = max(common(t) for t in infos)
                top = [t for t in infos if common(t) == best]
                if len(top) != 1:
                    raise InputError(f"'{self.path}': cannot tell which CameraInfo belongs to '{self.rgb.topic}': "
                                     f"{', '.join(t.topic for t in top)}; pass --camera-info-topic TOPIC")
                self.info_topic = top[0].topic

    def _read_camera_info(self, bag: _Bag, topics: _Topics) -> _CameraInfos:
        """The first CameraInfo with a valid K or P; the rest stream with the images in pass 2."""
        infos = _CameraInfos()
        for conn, _, raw in bag.messages(topics.by_name[self.info_topic].connections):
            infos.add_raw(raw, lambda r, c=conn: bag.deserialize(r, c))
            if infos.intrinsics:
                return infos
        raise InputError(f"'{self.path}': CameraInfo topic '{self.info_topic}' has no message with a valid K "
                         "or P matrix")

    def _choose_world_or_estimate(self, topics: _Topics) -> str | None:
        """The world frame of the camera's poses, or None when they are to be estimated:
        ``ingest.poses: estimate``, or ``auto`` with no transform chain that moves the camera."""
        mode = getattr(self.cfg, "poses", "given")
        if mode == "estimate":
            return None
        tree, cam = self.tree, self.camera_frame
        if mode == "auto" and not self.cfg.world_frame and not self.cfg.pose_topic:
            root = tree.root_of(cam) if cam in tree else cam
            if root == cam:
                self.stats.notes.append(f"no transform gives the camera frame '{cam}' a pose: estimating poses")
                return None
            if tree.is_static_chain(root, cam):
                self.stats.notes.append(f"the only transforms of '{cam}' are static ({root} → {cam}): "
                                        "estimating poses")
                return None
        return self._choose_world(topics)

    def _choose_world(self, topics: _Topics) -> str:
        tree, cam = self.tree, self.camera_frame
        if cam not in tree:
            poses = topics.of_type(*POSE_TYPES)
            hint = (f"; pose topics: {', '.join(t.label for t in poses)} (pass --pose-topic)" if poses else "")
            raise InputError(
                f"'{self.path}': no pose source for the camera frame '{cam}': tf frames found: "
                f"{', '.join(tree.frames) or 'none'}{hint}; pass --camera-frame FRAME if the camera is one of them")
        if self.cfg.world_frame:
            world = normalize_frame(self.cfg.world_frame)
            if world not in tree:
                raise InputError(f"'{self.path}': world frame '{world}' is not in the transform tree; frames: "
                                 f"{', '.join(tree.frames)}")
            if not tree.can_transform(world, cam):
                raise InputError(f"'{self.path}': no transform chain between world frame '{world}' and camera frame "
                                 f"'{cam}'; tree: {tree.describe()}")
            return world
        world = tree.root_of(cam)
        if world == cam:
            raise InputError(f"'{self.path}': camera frame '{cam}' is the root of its transform tree, so it has no "
                             f"pose; tree: {tree.describe()}; pass --world-frame or --pose-topic")
        if tree.is_static_chain(world, cam):
            self.stats.notes.append(f"the chain {world} → {cam} is static: every frame has the same pose")
        return world

    # -- pass 2 -----------------------------------------------------------------------------

    def frames(self) -> Iterator[EncodedFrame]:
        # With two workers reading and parsing (Python) run in a thread while the consumer
        # compresses and writes the previous row group (pyarrow, GIL released); reading a whole
        # row group ahead lets the two overlap fully. With one they take turns.
        from daaam_cli.core.workers import run_workers

        if run_workers() < 2:
            return self._frames()
        depth = max(PREFETCH_FRAMES, int(getattr(self.cfg, "row_group_frames", 0) or 0))
        return _prefetched(self._frames, depth)

    def _frames(self) -> Iterator[EncodedFrame]:
        cfg = self.cfg
        tol_pose = int(round(cfg.pose_tolerance_s * _NS))
        tol_sync = int(round(cfg.sync_tolerance_s * _NS))
        pairer = StreamPairer(tol_sync)
        self._instances = _NearestBuffer(tol_sync) if self.instance is not None else None
        self._first_size: tuple[int, int] | None = None
        self._unpaired_depth = 0
        self.stats = SourceStats(notes=list(self.stats.notes))
        role = {self.rgb.topic: "a", self.depth.topic: "b"}
        wanted = set(role) | {self.info_topic} | ({self.instance.topic} if self.instance is not None else set())
        bag, self._open_bag = (self._open_bag or _Bag(self.path).__enter__()), None
        with bag:
            conns = [c for c in bag.connections if c.topic in wanted]
            for conn, _, raw in bag.messages(conns):
                if conn.topic == self.info_topic:
                    self._infos.add_raw(raw, lambda r, c=conn: bag.deserialize(r, c))
                    continue
                msgtype = _norm_type(conn.msgtype)
                msg = parse_image_message(raw, msgtype, bag.is_ros1) or bag.deserialize(raw, conn)
                stamp = _stamp_ns(msg.header)
                if self._instances is not None and conn.topic not in role:
                    self._instances.add(stamp, self._decoder.instance(conn.topic, msgtype, msg))
                    continue
                if role[conn.topic] == "a":
                    item: Any = (stamp, self._decoder.colour(conn.topic, msgtype, msg))
                    self.stats.candidate_frames += 1
                else:
                    item = (stamp, self._decoder.depth(conn.topic, msgtype, msg))
                yield from self._emit(pairer.push(role[conn.topic], stamp, item), tol_pose)
            yield from self._emit(pairer.flush(), tol_pose)
        if self._infos.changes:
            self.stats.notes.append(f"camera info changes {self._infos.changes} times; each frame uses the latest")
        if self._unpaired_depth:
            self.stats.notes.append(f"{self._unpaired_depth} depth images had no colour image within "
                                    f"{cfg.sync_tolerance_s} s")

    def _emit(self, events: list[tuple[str, Any, Any, int]], tol_pose: int) -> Iterator[EncodedFrame]:
        for kind, a, b, _ in events:
            if kind == "drop_a":
                self.stats.dropped_no_pair += 1
                continue
            if kind == "drop_b":
                self._unpaired_depth += 1
                continue
            (rgb_stamp, (rgb_enc, rgb_bytes, rgb_size)), (depth_stamp, (d_enc, d_unit, d_bytes, d_size)) = a, b
            T = None
            if self.world_frame is not None:
                T = self.tree.lookup(self.world_frame, self.camera_frame, rgb_stamp, tol_pose)
                if T is None:
                    self.stats.dropped_no_pose += 1
                    continue
            if self._first_size is None:
                self._first_size = self._check_sizes(rgb_enc, rgb_bytes, rgb_size, d_enc, d_bytes, d_size)
            intr = self._infos.at(rgb_stamp)
            if intr.width == 0 or intr.height == 0:
                w, h = self._first_size
                intr = CameraIntrinsics(intr.fx, intr.fy, intr.cx, intr.cy, w, h, intr.distortion)
            elif (intr.width, intr.height) != self._first_size:
                w, h = self._first_size
                raise InputError(
                    f"'{self.path}': camera info '{self.info_topic}' is for {intr.width}×{intr.height} images but "
                    f"the colour images are {w}×{h}; pass --camera-info-topic with the matching one")
            inst_enc = inst_bytes = None
            if self._instances is not None:
                found = self._instances.take(rgb_stamp)
                if found is not None:
                    inst_enc, inst_bytes = found
            yield EncodedFrame(
                stamp_ns=rgb_stamp, T_world_cam=T, intrinsics=intr,
                rgb_encoding=rgb_enc, rgb_bytes=rgb_bytes,
                depth_encoding=d_enc, depth_unit_m=d_unit, depth_bytes=d_bytes,
                rgb_stamp_ns=rgb_stamp, depth_stamp_ns=depth_stamp,
                instance_encoding=inst_enc, instance_bytes=inst_bytes,
            )

    def _check_sizes(self, rgb_enc: str, rgb_bytes: bytes, rgb_size: tuple[int, int] | None,
                     d_enc: str, d_bytes: bytes, d_size: tuple[int, int] | None) -> tuple[int, int]:
        """First frame: colour and depth must have the same size; returns it (width, height)."""
        import cv2

        if rgb_size is None:
            img = cv2.imdecode(np.frombuffer(rgb_bytes, np.uint8), cv2.IMREAD_UNCHANGED)
            if img is None:
                raise InputError(f"'{self.path}': topic '{self.rgb.topic}': the first {rgb_enc} image does not decode")
            rgb_size = (img.shape[1], img.shape[0])
        if d_size is None:
            img = cv2.imdecode(np.frombuffer(d_bytes, np.uint8), cv2.IMREAD_UNCHANGED)
            if img is None or (d_enc == "png16" and img.dtype != np.uint16):
                raise InputError(f"'{self.path}': topic '{self.depth.topic}': the first depth image is not a "
                                 "16-bit PNG")
            d_size = (img.shape[1], img.shape[0])
        if rgb_size != d_size:
            raise InputError(
                f"'{self.path}': colour images on '{self.rgb.topic}' are {rgb_size[0]}×{rgb_size[1]} but depth "
                f"images on '{self.depth.topic}' are {d_size[0]}×{d_size[1]}; use a depth topic registered to "
                "the colour camera (e.g. aligned_depth_to_color) with --depth-topic")
        return rgb_size


class _Raised:
    def __init__(self, err: BaseException):
        self.err = err


_DONE = object()


def _prefetched(make: Callable[[], Iterator[Any]], depth: int) -> Iterator[Any]:
    """Run the generator ``make()`` in a thread, ``depth`` items ahead of the consumer.

    Exceptions are re-raised in the consumer; closing the consumer stops the thread.
    """
    q: queue.Queue[Any] = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def put(item: Any) -> bool:
        while not stop.is_set():
            try:
                q.put(item, timeout=0.05)
                return True
            except queue.Full:
                continue
        return False

    def run() -> None:
        gen = make()
        try:
            for item in gen:
                if not put(item):
                    return
            put(_DONE)
        except BaseException as err:  # handed to the consumer, raised there
            put(_Raised(err))
        finally:
            gen.close()

    worker = threading.Thread(target=run, name="daaam-bag-reader", daemon=True)
    worker.start()
    try:
        while True:
            item = q.get()
            if item is _DONE:
                return
            if isinstance(item, _Raised):
                raise item.err
            yield item
    finally:
        stop.set()
        worker.join()


# -- factories (registered in sources/registry.py) -------------------------------------------

def open_rosbag(path: Path, cfg: Any) -> RosbagSource:
    """ROS 1 ``.bag``, or a ROS 2 bag (folder with ``metadata.yaml``, ``.db3`` or ``.mcap`` file)."""
    return RosbagSource(_check_path(Path(path)), cfg, "rosbag")


def open_mcap(path: Path, cfg: Any) -> RosbagSource:
    """A plain MCAP file with ROS 2 messages."""
    return RosbagSource(_check_path(Path(path)), cfg, "mcap")


def _check_path(path: Path) -> Path:
    if not path.exists():
        raise InputError(f"input '{path}' does not exist")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise InputError(f"'{path}' is a folder without metadata.yaml, so not a ROS 2 bag")
    if path.is_file() and path.suffix.lower() not in (".bag", ".db3", ".mcap"):
        raise InputError(f"'{path}': unknown bag file type '{path.suffix}'; expected .bag, .db3 or .mcap")
    return path
