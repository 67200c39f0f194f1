"""Opening a recording with rosbags: :class:`_Bag` wraps an ``AnyReader`` over a ROS 1 bag, a ROS 2
bag (folder, ``.db3``, ``.mcap``) or a plain MCAP file, and turns every failure of opening,
iterating or deserialising into an :class:`~daaam_cli.errors.InputError` naming the file.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from daaam_cli.errors import DaaamError, InputError

# -- reading with one error boundary ---------------------------------------------------------

class _Bag:
    """An open rosbags reader whose failures become :class:`InputError` naming the file."""

    def __init__(self, path: Path):
        self.path = path
        self._reader: Any = None

    def _fail(self, err: BaseException, doing: str) -> InputError:
        text = " ".join(str(a) for a in err.args) or type(err).__name__
        return InputError(f"'{self.path}': cannot read the recording (rosbags, {doing}: {text}); "
                          "the file may be truncated, corrupt or not a ROS bag / MCAP file")

    def __enter__(self) -> _Bag:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        try:
            self._reader = AnyReader([self.path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
            self._reader.open()
        except DaaamError:
            raise
        except Exception as err:  # rosbags raises many types for broken files
            self._reader = None
            raise self._fail(err, "opening it") from None
        return self

    def __exit__(self, *exc: object) -> None:
        if self._reader is not None and self._reader.stack is not None:
            with contextlib.suppress(Exception):
                self._reader.close()

    @property
    def connections(self) -> list[Any]:
        return list(self._reader.connections)

    @property
    def is_ros1(self) -> bool:
        return not self._reader.is2

    def messages(self, connections: list[Any]) -> Iterator[tuple[Any, int, bytes]]:
        if not connections:
            return
        it = self._reader.messages(connections=connections)
        try:
            while True:
                try:
                    item = next(it)
                except StopIteration:
                    return
                except Exception as err:
                    raise self._fail(err, "reading messages") from None
                yield item
        finally:
            with contextlib.suppress(Exception):
                it.close()

    def deserialize(self, raw: bytes, conn: Any) -> Any:
        try:
            return self._reader.deserialize(raw, conn.msgtype)
        except Exception as err:
            raise self._fail(err, f"decoding a {conn.msgtype} message on '{conn.topic}'") from None

    def first(self, conn: Any) -> Any | None:
        for c, _, raw in self.messages([conn]):
            return self.deserialize(raw, c)
        return None

