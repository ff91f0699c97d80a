"""The demonstration file: the follower at the control rate, columnar, safe against crashes.

Format: an `Apache Arrow IPC stream <https://arrow.apache.org/docs/format/Columnar.html>`_
(``.arrows``; read it with ``pyarrow.ipc.open_stream``, or ``cell learn FILE``). Parquet keeps
its schema and row-group index in a footer written at close, so a killed writer leaves an
unreadable file; an IPC stream is a sequence of self-contained record batches, and each batch
here is written with one ``write`` call, so a crash or ``kill -9`` leaves every batch before it
readable. A file closed normally ends with the stream's end marker (``complete``); one without it
is what a stopped recorder left, up to its last batch.

One row per control tick of the follower (the master), all in SI units:

=================  =========================================================================
``tick``, ``t``    tick of the episode; simulated time since the episode started (s)
``q``, ``dq``      joint positions (rad) and velocities (rad/s), joints 1..7
``tau``            joint torques applied (N m)
``pos``, ``quat``  pose of the CoC used for learning (the wrist: flange) in the arm's base
                   frame: m; unit quaternion ``w, x, y, z``
``twist``          CoC velocity in the tool frame: ``vx, vy, vz`` (m/s), ``wx, wy, wz`` (rad/s)
``wrench_est``     the paper's estimate of the environment's wrench on the tool: minus the
                   follower's commanded controller wrench, tool frame, about the CoC (N, N m)
``wrench_ft``      the flange F/T sensor: environment wrench on the tool, tool weight removed,
                   flange frame about the flange origin (N, N m)
``wrench_cmd``     the controller's commanded wrench (eq. 1), tool frame, about the CoC
``leader_delta``   the leader's relative motion applied at this tick (m, rad, tool frame)
``leader_total``   the sum of those since the episode started
=================  =========================================================================

The schema's metadata key ``compliant_cell.demo`` holds a JSON object with the format name and
version, the cell's settings (source, angle, seed, standoff, both arms' parameters, tooltip
offsets, control rate) and the column units.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.ipc as ipc
from scipy.spatial.transform import Rotation

from ..protocol.errors import UserError
from .samples import Samples

__all__ = ["FORMAT", "FORMAT_VERSION", "COLUMNS", "WRENCH_SOURCES", "DemoFileError",
           "DemoWriter", "Demo", "read_demo"]

FORMAT = "compliant-cell demonstration"
FORMAT_VERSION = 1
META_KEY = b"compliant_cell.demo"
#: Arrow's end-of-stream marker: continuation token, zero length.
_EOS = b"\xff\xff\xff\xff\x00\x00\x00\x00"

#: The learner's choice of environment wrench -> column.
WRENCH_SOURCES = {"ft": "wrench_ft", "est": "wrench_est"}

#: name -> (width, unit); width 0: a scalar column.
COLUMNS: dict[str, tuple[int, str]] = {
    "tick": (0, "tick"), "t": (0, "s"), "q": (7, "rad"), "dq": (7, "rad/s"),
    "tau": (7, "N m"), "pos": (3, "m"), "quat": (4, "w x y z"), "twist": (6, "m/s, rad/s"),
    "wrench_est": (6, "N, N m"), "wrench_ft": (6, "N, N m"), "wrench_cmd": (6, "N, N m"),
    "leader_delta": (6, "m, rad"), "leader_total": (6, "m, rad"),
}


def _schema(meta: dict) -> pa.Schema:
    fields = [pa.field("tick", pa.int64(), nullable=False)]
    for name, (width, _) in COLUMNS.items():
        if name == "tick":
            continue
        kind = pa.float64() if width == 0 else pa.list_(pa.float64(), width)
        fields.append(pa.field(name, kind, nullable=False))
    doc = {"format": FORMAT, "version": FORMAT_VERSION,
           "units": {k: u for k, (_, u) in COLUMNS.items()}, **meta}
    return pa.schema(fields, metadata={META_KEY: json.dumps(doc).encode()})


class DemoFileError(UserError):
    """A demonstration file that cannot be used; the message names the file and the fault."""

    def __init__(self, path: str | os.PathLike, what: str):
        super().__init__(f"{path}: {what}")
        self.path, self.what = str(path), what


class DemoWriter:
    """Append rows (dicts of :data:`COLUMNS`), written in batches of ``batch_rows``; each batch
    reaches the file in one ``write`` and is flushed, so a crash loses at most the rows not yet
    batched. Use as a context manager, or call :meth:`close`."""

    def __init__(self, path: str | os.PathLike, meta: dict, batch_rows: int = 250):
        if batch_rows < 1:
            raise ValueError(f"batch_rows must be >= 1, got {batch_rows}")
        self.path = Path(path)
        self.schema = _schema(meta)
        self.batch_rows = batch_rows
        self.rows = 0
        self._pending: dict[str, list] = {name: [] for name in COLUMNS}
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._write(self.schema.serialize().to_pybytes())  # an empty recording still reads

    def _write(self, data: bytes) -> None:
        os.write(self._fd, data)  # one call per message: a crash never splits one
        os.fsync(self._fd)

    def append(self, row: dict) -> None:
        for name, (width, _) in COLUMNS.items():
            value = row[name]
            if width and len(value) != width:
                raise ValueError(f"column {name} needs {width} values, got {len(value)}")
            self._pending[name].append(value)
        if len(self._pending["tick"]) >= self.batch_rows:
            self.flush()

    def flush(self) -> None:
        n = len(self._pending["tick"])
        if n == 0:
            return
        arrays = []
        for field in self.schema:
            width = COLUMNS[field.name][0]
            values = self._pending[field.name]
            if width == 0:
                arrays.append(pa.array(values, type=field.type))
            else:
                flat = pa.array(np.asarray(values, dtype=float).ravel(), type=pa.float64())
                arrays.append(pa.FixedSizeListArray.from_arrays(flat, width))
        batch = pa.RecordBatch.from_arrays(arrays, schema=self.schema)
        self._write(batch.serialize().to_pybytes())
        self.rows += n
        self._pending = {name: [] for name in COLUMNS}

    def close(self) -> None:
        if self._fd < 0:
            return
        self.flush()
        self._write(_EOS)
        os.close(self._fd)
        self._fd = -1

    def __enter__(self) -> DemoWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass(frozen=True)
class Demo:
    """A demonstration read back: its columns as arrays, its metadata, and whether the file
    was closed normally (``complete``)."""

    path: str
    meta: dict
    columns: dict[str, np.ndarray]
    complete: bool

    @property
    def rows(self) -> int:
        return len(self.columns["tick"])

    def samples(self, wrench: str = "ft"):
        """The learner's input: time, CoC pose and the environment wrench, from the F/T
        sensor (``"ft"``) or the paper's estimate from the controller wrench (``"est"``)."""
        if wrench not in WRENCH_SOURCES:
            raise UserError(f"unknown wrench source {wrench!r}: one of "
                            f"{', '.join(WRENCH_SOURCES)}")
        if wrench == "ft" and self.meta.get("coc") != "wrist":
            raise UserError(f"{self.path}: the F/T wrench is about the flange, but the "
                            f"recording's CoC is {self.meta.get('coc')!r}")
        quat = self.columns["quat"]
        rot = Rotation.from_quat(quat[:, [1, 2, 3, 0]]).as_matrix()
        return Samples(t=self.columns["t"], pos=self.columns["pos"], rot=rot,
                       wrench=self.columns[WRENCH_SOURCES[wrench]])


def read_demo(path: str | os.PathLike) -> Demo:
    """Read a demonstration file; raises :class:`DemoFileError` naming the file and what is
    wrong (missing, a directory, unreadable, empty, not an Arrow stream, another format,
    truncated inside a batch, missing or mistyped columns)."""
    p = Path(path)
    if p.is_dir():
        raise DemoFileError(p, "is a directory, not a demonstration file")
    if not p.exists():
        raise DemoFileError(p, "no such file")
    if not p.is_file():
        raise DemoFileError(p, "not a regular file")
    size = p.stat().st_size
    if size == 0:
        raise DemoFileError(p, "the file is empty (0 bytes)")
    try:
        with open(p, "rb") as f:
            raw = f.read()
    except OSError as err:
        raise DemoFileError(p, f"cannot read it: {err.strerror}") from None
    try:
        reader = ipc.open_stream(pa.BufferReader(raw))
    except (pa.ArrowInvalid, OSError) as err:
        raise DemoFileError(p, f"not a demonstration: not an Arrow IPC stream ({err})") from None
    meta_raw = (reader.schema.metadata or {}).get(META_KEY)
    if meta_raw is None:
        raise DemoFileError(p, f"not a demonstration: an Arrow stream without the "
                               f"{META_KEY.decode()} metadata")
    try:
        meta = json.loads(meta_raw)
    except ValueError as err:
        raise DemoFileError(p, f"corrupt metadata: {err}") from None
    if meta.get("format") != FORMAT or meta.get("version") != FORMAT_VERSION:
        raise DemoFileError(p, f"format {meta.get('format')!r} version {meta.get('version')!r}"
                               f", expected {FORMAT!r} version {FORMAT_VERSION}")
    for name, (width, _) in COLUMNS.items():
        if name not in reader.schema.names:
            raise DemoFileError(p, f"column {name!r} is missing")
        kind = reader.schema.field(name).type
        if width and not (pa.types.is_fixed_size_list(kind) and kind.list_size == width):
            raise DemoFileError(p, f"column {name!r} is {kind}, expected {width} floats a row")
    batches, rows = [], 0
    while True:
        try:
            batch = reader.read_next_batch()
        except StopIteration:
            break
        except (pa.ArrowInvalid, OSError) as err:
            raise DemoFileError(p, f"truncated or corrupt after {rows} rows in "
                                   f"{len(batches)} complete batches ({size} bytes): {err}"
                                ) from None
        batches.append(batch)
        rows += batch.num_rows
    table = pa.Table.from_batches(batches, schema=reader.schema)
    columns = {}
    for name, (width, _) in COLUMNS.items():
        col = table.column(name).combine_chunks()
        if width:
            columns[name] = np.asarray(col.values.to_numpy(zero_copy_only=False),
                                       dtype=float).reshape(-1, width)
        else:
            columns[name] = col.to_numpy(zero_copy_only=False)
    for name, values in columns.items():
        if values.dtype.kind == "f" and not np.all(np.isfinite(values)):
            raise DemoFileError(p, f"column {name!r} holds non-finite values")
    return Demo(path=str(p), meta=meta, columns=columns, complete=raw.endswith(_EOS))
