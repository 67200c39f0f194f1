"""Topic discovery: the recording's topics (:class:`TopicInfo`, with the encoding and frame of the
first image message), the role tests (colour, depth, instance), and :class:`_Topics`, which picks
the topic for a role and words the errors that list the available topics.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from daaam_cli.errors import InputError
from daaam_cli.sources.rosbag.bag import _Bag
from daaam_cli.sources.rosbag.messages import (
    COLOUR_ENCODINGS,
    COMPRESSED,
    DEPTH_ENCODINGS,
    IMAGE,
    IMAGE_TYPES,
    INSTANCE_WORDS,
    _norm_type,
)
from daaam_cli.sources.tf_tree import normalize_frame

# -- topic selection -------------------------------------------------------------------------

@dataclass
class TopicInfo:
    topic: str
    msgtype: str
    count: int
    connections: list[Any] = field(default_factory=list)
    encoding: str = ""  # Image.encoding or CompressedImage.format of the first message
    frame_id: str = ""

    @property
    def label(self) -> str:
        enc = f", {self.encoding}" if self.encoding else ""
        return f"{self.topic} ({self.msgtype}{enc})"


def _is_depth(t: TopicInfo) -> bool:
    name = t.topic.lower()
    return ("depth" in name or t.encoding in DEPTH_ENCODINGS or "compresseddepth" in t.encoding.lower())


def _is_instance(t: TopicInfo) -> bool:
    name = t.topic.lower()
    return any(w in name for w in INSTANCE_WORDS)


def _is_colour(t: TopicInfo) -> bool:
    if _is_instance(t) or _is_depth(t):
        return False
    name = t.topic.lower()
    if t.msgtype == COMPRESSED:
        return True
    return t.encoding in COLOUR_ENCODINGS or any(w in name for w in ("color", "colour", "rgb", "image"))


def _drop_transport_duplicates(cands: list[TopicInfo]) -> list[TopicInfo]:
    """``/x`` and ``/x/compressed`` are the same stream: keep the raw one."""
    names = {c.topic for c in cands}
    return [c for c in cands if not any(c.topic == f"{n}/{s}" for n in names
                                        for s in ("compressed", "compressedDepth"))]


def _namespace(topic: str) -> str:
    for suffix in ("/compressed", "/compressedDepth"):
        if topic.endswith(suffix):
            topic = topic[: -len(suffix)]
    return topic.rsplit("/", 1)[0]


class _Topics:
    """The bag's topics and the choice of which plays which role."""

    def __init__(self, path: Path, bag: _Bag):
        self.path = path
        self.by_name: dict[str, TopicInfo] = {}
        for c in bag.connections:
            msgtype = _norm_type(c.msgtype)
            t = self.by_name.setdefault(c.topic, TopicInfo(c.topic, msgtype, 0))
            t.count += int(c.msgcount)
            t.connections.append(c)
        for t in self.by_name.values():
            if t.msgtype in IMAGE_TYPES and t.count:
                msg = bag.first(t.connections[0])
                if msg is not None:
                    t.encoding = str(msg.encoding if t.msgtype == IMAGE else msg.format)
                    t.frame_id = normalize_frame(str(msg.header.frame_id))

    def of_type(self, *msgtypes: str) -> list[TopicInfo]:
        return [t for t in self.by_name.values() if t.msgtype in msgtypes]

    def available(self, msgtypes: Iterable[str] | None = None) -> str:
        ts = sorted(self.by_name.values(), key=lambda t: t.topic)
        if msgtypes is not None:
            ts = [t for t in ts if t.msgtype in tuple(msgtypes)] or ts
        return ", ".join(t.label for t in ts) or "none"

    def explicit(self, topic: str, flag: str, msgtypes: tuple[str, ...]) -> TopicInfo:
        t = self.by_name.get(topic)
        if t is None:
            raise InputError(f"topic '{topic}' not in '{self.path}'; available: {self.available()}")
        if t.msgtype not in msgtypes:
            raise InputError(f"topic '{topic}' in '{self.path}' is {t.msgtype}, expected "
                             f"{' or '.join(msgtypes)} for {flag}; candidates: {self.available(msgtypes)}")
        return t

    def choose(self, role: str, flag: str, cands: list[TopicInfo], prefer: list[Any]) -> TopicInfo:
        """One candidate, narrowed by the ``prefer`` predicates in turn; else an InputError."""
        cands = _drop_transport_duplicates(cands)
        for pred in prefer:
            if len(cands) <= 1:
                break
            narrowed = [c for c in cands if pred(c)]
            if narrowed:
                cands = narrowed
        if len(cands) == 1:
            return cands[0]
        if not cands:
            raise InputError(f"'{self.path}' has no {role} image topic; image topics: "
                             f"{self.available(IMAGE_TYPES)}; pass {flag} TOPIC")
        raise InputError(f"'{self.path}' has several {role} image topics: "
                         f"{', '.join(c.label for c in cands)}; pass {flag} TOPIC to choose one")

