"""Parsing helpers shared by the mesh readers: reading (and decompressing) a file within a
size limit, numbers and indices with checks, fan triangulation, the final checks on a mesh.
Every problem raises `MeshReadError` with the file name first.

Memory. `_read_bytes` refuses a file whose content (after decompression) passes
``max_bytes`` before holding more than that, and decompresses in steps. `_numbers` parses
text in steps of `_CHUNK` bytes into one array grown in place (float64, or int32/int64 for
integer elements), one element at a time, so parsing holds the text, 8 bytes per number (4
for int32) and 4 per line, plus a few times `_CHUNK`. Measured bounds: docs/refusals.md.
"""

from __future__ import annotations

import os
import re
import zlib
from dataclasses import dataclass
from io import BytesIO as _BytesIO
from pathlib import Path

import numpy as np

from facegeo.core.errors import MeshError, MeshReadError
from facegeo.core.tolerances import MAX_MESH_BYTES
from facegeo.mesh.base import Mesh

#: File name endings `read_mesh` understands (case-insensitive; each may also end in ``.gz``).
SUPPORTED_EXTENSIONS = (".ply", ".obj", ".off", ".stl", ".vtk", ".abs", ".bnt")

#: Bytes of text `_numbers` parses per step (whole lines), and of output per decompression step.
_CHUNK = 1 << 20

#: Whitespace bytes: space, tab, newline, vertical tab, form feed, carriage return.
_WS_LUT = np.zeros(256, dtype=bool)
_WS_LUT[[9, 10, 11, 12, 13, 32]] = True

#: What pandas' parser (as `_numbers` calls it) reads as a number; used to point at a bad one.
_NUMBER = re.compile(rb"[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"
                     rb"|[iI][nN][fF](?:[iI][nN][iI][tT][yY])?)|nan|NaN|NAN|-nan")


def mesh_format(path: str | os.PathLike) -> str:
    """The format `read_mesh` would use for `path`: one of `SUPPORTED_EXTENSIONS`.

    A trailing ``.gz`` is ignored. Raises `MeshReadError` for an unsupported ending.
    """
    name = Path(path).name.lower()
    if name.endswith(".gz"):
        name = name[:-3]
    ext = os.path.splitext(name)[1]
    if ext not in SUPPORTED_EXTENSIONS:
        shown = repr(ext) if ext else "no extension"
        raise _err(str(path), f"unsupported file type ({shown}); supported: "
                   + ", ".join(SUPPORTED_EXTENSIONS) + " (optionally gzip-compressed, .gz)")
    return ext


def _err(name: str, problem: str) -> MeshReadError:
    return MeshReadError(f"{name}: {problem}")


def _mib(size: int) -> str:
    return f"{size / 2 ** 20:.1f} MiB"


def _read_bytes(path: Path, max_bytes: int = MAX_MESH_BYTES) -> bytes | bytearray:
    """The content of `path`, gunzipped when its name ends in ``.gz``.

    Raises `MeshReadError` for a missing, unreadable, empty or corrupt file, and for one whose
    content (after decompression) passes `max_bytes`: a 4 MB gzip file can hold 1 GB.
    """
    name = str(path)
    if not path.exists():
        raise _err(name, "no such file")
    if not path.is_file():
        raise _err(name, "not a regular file")
    limit = int(max_bytes)
    try:
        size = path.stat().st_size
        if size > limit:
            raise _err(name, f"the file is {_mib(size)}, more than the {_mib(limit)} a mesh "
                       "file may hold (read_mesh's max_bytes)")
        data = path.read_bytes()
    except OSError as exc:
        raise _err(name, f"cannot be read ({exc.strerror or exc})") from exc
    if path.name.lower().endswith(".gz"):
        if not data:
            raise _err(name, "file is empty")
        data = _gunzip(name, data, limit)
    if not data or data.isspace():
        raise _err(name, "file is empty")
    return data


_ZEROS = re.compile(rb"\0*")


def _gunzip(name: str, data: bytes, limit: int) -> bytearray:
    """Decompress every gzip member of `data` (zlib checks each member's CRC-32 and length),
    feeding and taking `_CHUNK` bytes at a time, refusing output past `limit` bytes before it
    is held."""
    out = bytearray()
    view = memoryview(data)
    pos = 0
    while True:
        stream = zlib.decompressobj(wbits=16 + zlib.MAX_WBITS)
        pending = b""
        while not stream.eof:
            if not pending and pos < len(data):
                pending = view[pos: pos + _CHUNK]
                pos += len(pending)
            try:
                chunk = stream.decompress(pending, _CHUNK)
            except zlib.error as exc:
                raise _err(name, f"not a valid gzip file ({exc})") from None
            out += chunk
            if len(out) > limit:
                raise _err(name, f"decompresses to more than {_mib(limit)}, the most a mesh "
                           f"file may hold (read_mesh's max_bytes); the compressed file is "
                           f"{_mib(len(data))}")
            pending = stream.unconsumed_tail
            if not chunk and not pending and pos >= len(data) and not stream.eof:
                raise _err(name, "truncated gzip file (the compressed data ends early)")
        pos -= len(stream.unused_data)             # the next member starts here
        pos = _ZEROS.match(data, pos).end()         # gzip allows zeros after a member
        if pos >= len(data):
            return out
        if data[pos: pos + 2] != b"\x1f\x8b":
            raise _err(name, f"not a valid gzip file ({len(data) - pos} bytes of other data "
                       "after the compressed data)")


def _line_chunks(data: bytes | bytearray, start: int, end: int):
    """``(lo, hi)`` pieces of ``data[start:end]`` of about `_CHUNK` bytes, each ending after a
    newline (or at `end`)."""
    pos = start
    while pos < end:
        stop = min(end, pos + _CHUNK)
        if stop < end:
            k = data.rfind(b"\n", pos, stop)
            if k < 0:
                k = data.find(b"\n", stop, end)
            stop = end if k < 0 else k + 1
        yield pos, stop
        pos = stop


def _line_ends(newline: np.ndarray) -> np.ndarray:
    """Index of each line's last byte in a piece of whole lines (its newline, or the piece's
    last byte for a last line without one)."""
    ends = np.flatnonzero(newline)
    if len(newline) and not newline[-1]:
        ends = np.append(ends, len(newline) - 1)
    return ends


def _spans(n: int, starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
    """(n,) bool, True on every ``[starts[i], stops[i])`` (disjoint, in order)."""
    keep = stops > starts  # without the empty ones, starts (and stops) are all distinct
    delta = np.zeros(n + 1, np.int8)
    delta[starts[keep]] += 1
    delta[stops[keep]] -= 1
    return np.cumsum(delta[:n], dtype=np.int8).view(bool)


def _comments(c: np.ndarray, ends: np.ndarray, mark: int) -> np.ndarray:
    """(n,) bool, True from each line's first `mark` byte to its end (its newline excluded)."""
    hits = np.flatnonzero(c == mark)
    line = np.searchsorted(ends, hits)
    first = hits[np.r_[True, line[1:] != line[:-1]]]
    stop = ends[line[np.r_[True, line[1:] != line[:-1]]]]
    stop = np.where(c[stop] == 10, stop, stop + 1)
    return _spans(len(c), first, stop)


class _Grow:
    """A 1-D array appended to in place (grown by a quarter at a time where the allocator can
    extend it), so that gathering pieces never holds them twice."""

    def __init__(self, dtype):
        self.data, self.size = np.empty(0, dtype), 0

    def add(self, values: np.ndarray) -> None:
        need = self.size + len(values)
        if need > len(self.data):
            self.data.resize(max(need, len(self.data) * 5 // 4, 1024), refcheck=False)
        self.data[self.size: need] = values
        self.size = need

    def array(self) -> np.ndarray:
        self.data.resize(self.size, refcheck=False)
        return self.data


@dataclass
class _Numbers:
    """The numbers of a text block, line by line (see `_numbers`).

    Attributes
    ----------
    counts : (r,) int32
        Numbers on each line that has any, in order (a *record*).
    values : (sum(counts),) float64 (int64 with ``integers``)
        Every number, in order.
    blank : (b,) int64
        Lines without numbers, counted from the block's first line (0).
    first_line : int
        The file's line number (1-based) of the block's first line.
    stop : int
        Offset in the data just after the last line read.
    """

    counts: np.ndarray
    values: np.ndarray
    blank: np.ndarray
    first_line: int
    stop: int = 0

    def line(self, record: int) -> int:
        """The file's line number (1-based) of record `record` (or of the line after the last
        record, for ``record == len(counts)``)."""
        shift = self.blank - np.arange(len(self.blank))
        return self.first_line + int(record) + int(np.searchsorted(shift, record, side="right"))


_NA = ["nan", "NaN", "NAN", "-nan"]


def _parse_column(text: bytes, dtype) -> np.ndarray | None:
    """One number per line of `text` as `dtype` (pandas' C parser), or None if any fails."""
    import pandas as pd

    try:
        frame = pd.read_csv(_BytesIO(text), header=None, dtype=dtype, engine="c",
                            keep_default_na=False, na_values=_NA if dtype == np.float64 else [],
                            quoting=3, skip_blank_lines=True)
    except (ValueError, OverflowError, pd.errors.ParserError):
        return None
    if frame.shape[1] != 1:
        return None
    return frame.iloc[:, 0].to_numpy(dtype=dtype)


def _numbers(name: str, data: bytes | bytearray, start: int = 0, end: int | None = None,
             what: str = "the data", first_line: int = 1, comment: bytes | None = None,
             file_lines: np.ndarray | None = None, records: int | None = None,
             integers: bool | str = False, int_dtype=np.int64) -> _Numbers:
    r"""Every whitespace-separated number of ``data[start:end]``, with how many each line holds.

    Lines end at ``\n`` (``\r\n`` too; a block with ``\r`` alone uses that). With `comment`
    (one byte, e.g. ``b"#"``), the rest of a line from it on is ignored. With `records`, the
    block ends after that many lines holding numbers (`_Numbers.stop` says where). Numbers are
    read by pandas' C parser (exact, about 5 x faster than numpy's string conversion): decimal
    and exponent forms, ``inf``, ``infinity`` and ``nan`` (any case for the first two); with
    `integers`, as `int_dtype` (a number with a fraction or past that type's range is
    refused; with ``"try"``, integers while every number is one, else float64).
    Anything else raises `MeshReadError` naming the line (`file_lines`: the file's line
    number of each line of the block, when the block was gathered from scattered lines).

    The text is read in steps of `_CHUNK` bytes; the values go to one array grown in place,
    so the memory held is the values (8 bytes each), 4 bytes per line and a few `_CHUNK`.
    """
    end = len(data) if end is None else end
    if data.find(b"\n", start, end) < 0 and data.find(b"\r", start, end) >= 0:
        data, start, end = bytes(data[start:end]).replace(b"\r", b"\n"), 0, end - start
    dtype = int_dtype if integers else np.float64
    counts, blanks = [], []
    values = np.empty(0, dtype)
    n_values, taken, line0, stop = 0, 0, 0, start
    mark = None if comment is None else comment[0]
    for lo, hi in _line_chunks(data, start, end):
        if records is not None and taken >= records:
            break
        c = np.frombuffer(data, dtype=np.uint8, count=hi - lo, offset=lo)
        ws = _WS_LUT[c]
        ends = _line_ends(c == 10)
        if mark is not None and data.find(comment, lo, hi) >= 0:
            dropped = _comments(c, ends, mark)
            ws |= dropped
            c = np.where(dropped, np.uint8(32), c)
            del dropped
        starts = ~ws
        starts[1:] &= ws[:-1]
        per_line = np.diff(np.searchsorted(np.flatnonzero(starts), ends, side="right"),
                           prepend=0)
        del starts
        if records is not None:
            full = taken + np.cumsum(per_line > 0)
            if full[-1] >= records:  # the block ends in this step: cut after that line
                k = int(np.searchsorted(full, records))
                per_line, ends = per_line[: k + 1], ends[: k + 1]
                c, ws = c[: ends[-1] + 1], ws[: ends[-1] + 1]
        stop = lo + int(ends[-1]) + 1
        taken += int(np.count_nonzero(per_line))
        blanks.append(np.flatnonzero(per_line == 0) + line0)
        counts.append(per_line[per_line > 0].astype(np.int32))
        total = int(per_line.sum())
        if total:
            text = np.where(ws, np.uint8(10), c).tobytes()
            column = _parse_column(text, dtype)
            if column is None and integers == "try":  # not all integers: floats from now on
                column = _parse_column(text, np.float64)
                if column is not None:
                    dtype, values = np.float64, values.astype(np.float64)
            elif column is None and integers:
                column = _integral(name, _parse_column(text, np.float64), per_line, what,
                                   first_line + line0, line0, file_lines, dtype)
            if column is None or len(column) != total:
                raise _bad_number(name, c, what, first_line + line0, line0, file_lines)
            if n_values + total > len(values):  # grow in place where the allocator can
                estimate = int((n_values + total) * (end - start) / (stop - start) * 1.05) + 16
                values.resize(max(estimate, n_values + total, 2 * len(values)), refcheck=False)
            values[n_values: n_values + total] = column
            n_values += total
            del column, text
        line0 += len(ends)
    values.resize(n_values, refcheck=False)
    return _Numbers(np.concatenate(counts) if counts else np.empty(0, np.int32), values,
                    np.concatenate(blanks) if blanks else np.empty(0, np.int64), first_line,
                    stop)


def _integral(name: str, column: np.ndarray | None, per_line: np.ndarray, what: str,
              line: int, line0: int, file_lines: np.ndarray | None, dtype=np.int64
              ) -> np.ndarray | None:
    """`column` (floats, or None when not all numbers) as `dtype` when each is an integer
    within its range; raises naming the line of the first that is not."""
    if column is None:
        return None
    info = np.iinfo(dtype)
    bad = ~(np.isfinite(column) & (column == np.round(column)) & (column >= info.min)
            & (column <= info.max))
    if bad.any():
        i = int(np.argmax(bad))
        k = int(np.searchsorted(np.cumsum(per_line), i, side="right"))
        at = line + k if file_lines is None else int(file_lines[line0 + k])
        problem = ("is not an integer" if column[i] != np.round(column[i]) or
                   not np.isfinite(column[i]) else f"does not fit the {np.dtype(dtype)} it is")
        raise _err(name, f"line {at}: {column[i]:.6g} in {what} {problem}")
    return column.astype(dtype)


def _bad_number(name: str, chunk: np.ndarray, what: str, line: int, line0: int = 0,
                file_lines: np.ndarray | None = None) -> MeshReadError:
    """The error for the first token of `chunk` (text, whole lines; its first line is the
    file's `line`, or ``file_lines[line0]``) that is not a number."""
    for i, row in enumerate(chunk.tobytes().split(b"\n")):
        for token in row.split():
            if not _NUMBER.fullmatch(token):
                at = line + i if file_lines is None else int(file_lines[line0 + i])
                shown = token[:40].decode("latin-1")
                return _err(name, f"line {at}: malformed number {shown!r} in {what}")
    at = line if file_lines is None else int(file_lines[line0])
    return _err(name, f"malformed number in {what} (from line {at} on)")


def _count(token: str | bytes) -> int:
    """A header count: ASCII digits with an optional sign (``int`` alone would also take
    ``1_0`` or other scripts' digits); raises ValueError otherwise."""
    text = token.decode("latin-1") if isinstance(token, (bytes, bytearray)) else token
    if not re.fullmatch(r"[+-]?[0-9]+", text):
        raise ValueError(f"not an integer: {text!r}")
    return int(text)


def _to_index(name: str, values: np.ndarray, what: str) -> np.ndarray:
    values = np.asarray(values)
    if np.issubdtype(values.dtype, np.integer):
        return values  # as they are: every consumer checks the range itself
    if values.size and not (np.isfinite(values).all() and np.all(values == np.round(values))):
        raise _err(name, f"non-integer index in {what}")
    if values.size and np.abs(values).max() >= 2.0 ** 62:
        raise _err(name, f"index {values[np.argmax(np.abs(values))]:.6g} in {what} is out of "
                   f"range")
    return values.astype(np.int64)


def _check_polygons(name: str, counts: np.ndarray, flat: np.ndarray, n_vertices: int,
                    base: int = 0) -> None:
    """Raise when a polygon has < 3 corners or refers past the vertex list."""
    if counts.size and counts.min() < 3:
        i = int(np.flatnonzero(counts < 3)[0])
        raise _err(name, f"face {i + base} has {int(counts[i])} vertices (a face needs at least 3)")
    bad = (flat < 0) | (flat >= n_vertices)
    if bad.any():
        pos = int(np.flatnonzero(bad)[0])
        face = int(np.searchsorted(np.cumsum(counts), pos, side="right"))
        raise _err(name, f"face {face + base} refers to vertex {int(flat[pos]) + base}, but the "
                   f"file has only {n_vertices} vertices "
                   f"({int(bad.sum())} out-of-range indices in all)")


def _fan(counts: np.ndarray, flat: np.ndarray) -> np.ndarray:
    """Fan-triangulate polygons given as corner counts and concatenated corners."""
    counts = np.asarray(counts, dtype=np.int64)
    flat = np.asarray(flat)
    if not np.issubdtype(flat.dtype, np.integer):
        flat = flat.astype(np.int64)
    if counts.size == 0:
        return np.empty((0, 3), dtype=np.int64)
    if np.all(counts == 3):
        return flat.reshape(-1, 3)
    starts = np.cumsum(counts) - counts
    ntri = counts - 2
    poly = np.repeat(np.arange(len(counts)), ntri)
    j = np.arange(int(ntri.sum())) - np.repeat(np.cumsum(ntri) - ntri, ntri) + 1
    s = starts[poly]
    return np.stack([flat[s], flat[s + j], flat[s + j + 1]], axis=1)


def _finish(name: str, vertices: np.ndarray, triangles: np.ndarray,
            vertex_data: dict[str, np.ndarray], allow_empty: bool) -> Mesh:
    """Check coordinates and indices, drop repeated-corner triangles, build the Mesh."""
    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    triangles = np.asarray(triangles)
    if not np.issubdtype(triangles.dtype, np.integer):
        triangles = triangles.astype(np.int64)
    triangles = triangles.reshape(-1, 3)
    n = len(vertices)
    bad = ~np.isfinite(vertices).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise _err(name, f"{int(bad.sum())} vertices have non-finite coordinates (NaN or inf), "
                   f"first vertex {i}: {tuple(float(v) for v in vertices[i])}")
    if n > np.iinfo(np.int32).max:
        raise _err(name, f"{n} vertices exceed the int32 index range")
    if triangles.size:
        if triangles.min() < 0 or triangles.max() >= n:
            out = (triangles < 0) | (triangles >= n)
            t = int(np.flatnonzero(out.any(axis=1))[0])
            raise _err(name, f"triangle {t} refers to vertex {int(triangles[t][out[t]][0])}, "
                       f"but the file has only {n} vertices")
        triangles = triangles.astype(np.int32, copy=False)
        keep = ((triangles[:, 0] != triangles[:, 1]) & (triangles[:, 1] != triangles[:, 2])
                & (triangles[:, 2] != triangles[:, 0]))
        if not keep.all():
            triangles = triangles[keep]
    if len(triangles) == 0 and not allow_empty:
        raise MeshError(f"{name}: no triangles (the file has {n} vertices and no usable faces)")
    return Mesh(vertices, triangles.astype(np.int32, copy=False), vertex_data, name)


def _colors(values: np.ndarray, integer: bool) -> np.ndarray:
    """Colours as uint8 (integers 0..255 or floats 0..1 in the file)."""
    values = np.asarray(values, dtype=np.float64)
    if not integer and values.size and values.max() <= 1.0:
        return values
    return np.clip(np.round(values), 0, 255).astype(np.uint8)
