"""Self-describing Parquet tables.

Every table carries a JSON header under the file-metadata key ``daaam`` with the artifact
``format`` name, its ``schema_version`` (``MAJOR.MINOR``), the ``producer`` (tool name and
version), the ``config_hash`` of the stage that wrote it, and free ``extra`` fields.

Compatibility rule: a reader accepts any file whose major version equals the one it was
written for (minor versions only add columns); a different major is refused with a message
saying which version was found and how to regenerate the artifact.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from daaam_cli import __version__
from daaam_cli.artifacts.atomic import atomic_path
from daaam_cli.errors import ArtifactError

HEADER_KEY = b"daaam"


@dataclass(frozen=True)
class TableHeader:
    format: str
    schema_version: str
    producer: str = f"daaam {__version__}"
    config_hash: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> bytes:
        return json.dumps(
            {
                "format": self.format,
                "schema_version": self.schema_version,
                "producer": self.producer,
                "config_hash": self.config_hash,
                "extra": self.extra,
            },
            default=str,
        ).encode()

    @staticmethod
    def from_json(blob: bytes) -> TableHeader:
        data = json.loads(blob)
        return TableHeader(
            format=data["format"],
            schema_version=data["schema_version"],
            producer=data.get("producer", ""),
            config_hash=data.get("config_hash", ""),
            extra=data.get("extra", {}),
        )

    @property
    def major(self) -> int:
        return int(self.schema_version.split(".")[0])


def _with_header(schema: Any, header: TableHeader) -> Any:
    meta = dict(schema.metadata or {})
    meta[HEADER_KEY] = header.to_json()
    return schema.with_metadata(meta)


# Binary blobs (encoded or raw images) are written without dictionary encoding or min/max
# statistics, which cost more than the compression and serve no reader, and with LZ4: raw
# 16-bit depth compresses 1.6× faster than with zstd and decompresses 2.3× faster, for 1.6×
# the size; JPEG/PNG bytes do not compress either way.
BLOB_COMPRESSION = "lz4"


def _writer_options(schema: Any, compression: str, blob_compression: str) -> dict[str, Any]:
    import pyarrow as pa

    def is_blob(f: Any) -> bool:
        return bool(pa.types.is_binary(f.type) or pa.types.is_large_binary(f.type))

    plain = [f.name for f in schema if not is_blob(f)]
    return {
        "compression": {f.name: (blob_compression if is_blob(f) else compression) for f in schema},
        "use_dictionary": plain,
        "write_statistics": plain,
    }


def write_table(path: Path, table: Any, header: TableHeader, compression: str = "zstd",
                blob_compression: str = BLOB_COMPRESSION) -> None:
    """Write a pyarrow table atomically with ``header`` in its file metadata."""
    import pyarrow.parquet as pq

    table = table.replace_schema_metadata(_with_header(table.schema, header).metadata)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, **_writer_options(table.schema, compression, blob_compression))


class TableWriter:
    """Streaming, atomic Parquet writer (one row group per ``write`` call).

    Use as a context manager; the file appears under its final name only when the block
    exits without an exception.
    """

    def __init__(self, path: Path, schema: Any, header: TableHeader, compression: str = "zstd",
                 blob_compression: str = BLOB_COMPRESSION):
        self.path = Path(path)
        self.schema = _with_header(schema, header)
        self.compression = compression
        self.blob_compression = blob_compression
        self._ctx: Any = None
        self._writer: Any = None
        self.rows = 0

    def __enter__(self) -> TableWriter:
        import pyarrow.parquet as pq

        self._ctx = atomic_path(self.path)
        tmp = self._ctx.__enter__()
        self._writer = pq.ParquetWriter(tmp, self.schema,
                                        **_writer_options(self.schema, self.compression, self.blob_compression))
        return self

    def write(self, columns: dict[str, Any]) -> None:
        import pyarrow as pa

        batch = pa.Table.from_pydict(columns, schema=self.schema)
        self._writer.write_table(batch)
        self.rows += batch.num_rows

    def write_arrow(self, table: Any) -> None:
        """One row group from a pyarrow table with this writer's columns."""
        table = table.cast(self.schema)
        self._writer.write_table(table)
        self.rows += table.num_rows

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        try:
            self._writer.close()
        finally:
            self._ctx.__exit__(exc_type, exc, tb)


def read_header(path: Path) -> TableHeader:
    import pyarrow.parquet as pq

    path = Path(path)
    if not path.is_file():
        raise ArtifactError(f"artifact '{path}' does not exist")
    try:
        meta = pq.read_schema(path).metadata or {}
    except Exception as exc:  # pyarrow raises several types for corrupt files
        raise ArtifactError(f"artifact '{path}' is not a readable Parquet file: {exc}") from None
    if HEADER_KEY not in meta:
        raise ArtifactError(f"artifact '{path}' has no daaam header; it was not written by daaam")
    return TableHeader.from_json(meta[HEADER_KEY])


def check_header(path: Path, expected_format: str, supported_major: int) -> TableHeader:
    """Read and validate the header; refuse another format or an incompatible major."""
    header = read_header(path)
    if header.format != expected_format:
        raise ArtifactError(
            f"artifact '{path}' is a '{header.format}' table, expected '{expected_format}'"
        )
    if header.major != supported_major:
        raise ArtifactError(
            f"artifact '{path}' has schema {header.format} v{header.schema_version} "
            f"(written by {header.producer}); this daaam reads v{supported_major}.x — "
            "rerun the stage that produced it with --force"
        )
    return header


def read_table(path: Path, expected_format: str, supported_major: int, columns: list[str] | None = None) -> Any:
    import pyarrow.parquet as pq

    check_header(path, expected_format, supported_major)
    try:
        return pq.read_table(path, columns=columns)
    except Exception as exc:
        raise ArtifactError(f"artifact '{path}' could not be read: {exc}") from None


def iter_batches(
    path: Path, expected_format: str, supported_major: int, columns: list[str] | None = None, batch_size: int = 64
) -> Iterator[Any]:
    """Stream record batches of a table (memory bounded by ``batch_size`` rows).

    ``pre_buffer=False``: with pyarrow's default read-ahead the memory pool kept every row group
    it had read (about 150 kB more per 320×240 frame, for as long as the iterator lived); without
    it the pool stays at one row group.
    """
    import pyarrow.parquet as pq

    check_header(path, expected_format, supported_major)
    try:
        pf = pq.ParquetFile(path, pre_buffer=False)
        yield from pf.iter_batches(batch_size=batch_size, columns=columns)
    except ArtifactError:
        raise
    except Exception as exc:
        raise ArtifactError(f"artifact '{path}' could not be read: {exc}") from None
