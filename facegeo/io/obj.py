"""Wavefront OBJ: vertices (with optional colours), normals, polygon faces.

Read without per-line Python work: each piece of whole lines (`facegeo.io._parse._CHUNK`
bytes) is split with numpy into its ``v``, ``vn`` and ``f`` lines, whose numbers
`facegeo.io._parse._numbers` parses; every other line (``vt``, ``g``, ``usemtl``, ...) and
everything after a ``#`` is skipped. A ``v`` line must hold 3, 4 (``w``), 6 or 7 (colours)
numbers, a ``vn`` line 3, a face corner ``v``, ``v/vt``, ``v//vn`` or ``v/vt/vn`` with integer
indices (negative ones count back from the last vertex defined so far).
"""

from __future__ import annotations

import numpy as np

from facegeo.io._parse import (
    _WS_LUT,
    _colors,
    _comments,
    _err,
    _fan,
    _finish,
    _Grow,
    _line_chunks,
    _line_ends,
    _numbers,
    _spans,
    _to_index,
)
from facegeo.mesh.base import Mesh

#: Numbers a ``v`` line may hold: x y z, x y z w, x y z r g b, x y z w r g b.
_V_WIDTHS = (3, 4, 6, 7)
#: The line keywords read; every other line is skipped.
_KEYWORDS = ("v", "vn", "f")


class _Lines:
    """What the file's ``v``, ``vn`` or ``f`` lines hold, gathered piece by piece."""

    def __init__(self):
        self.lines = _Grow(np.int64)      # the file's line numbers (1-based)
        self.counts = _Grow(np.int64)     # numbers (v, vn) or corners (f) per line
        self.values = _Grow(np.float64)   # the numbers (f: the vertex index of each corner)
        self.normals = _Grow(np.float64)  # f: each corner's normal index
        self.all_normals = True           # f: every corner has one


def _split(name: str, piece: bytes | bytearray, lo: int, hi: int, line0: int,
           kinds: dict[str, _Lines]) -> int:
    """Sort the lines of ``piece[lo:hi]`` (whole lines ending in a newline; the first is the
    file's line ``line0 + 1``) into `kinds`; returns the number of lines."""
    c = np.frombuffer(piece, dtype=np.uint8, count=hi - lo, offset=lo)
    ends = _line_ends(c == 10)
    ws = _WS_LUT[c]
    if piece.find(b"#", lo, hi) >= 0:  # a comment runs to the end of its line
        dropped = _comments(c, ends, ord("#"))
        ws |= dropped
        c = np.where(dropped, np.uint8(32), c)
    token = ~ws
    token[1:] &= ws[:-1]
    starts = np.flatnonzero(token)
    del token
    line_start = np.r_[0, ends[:-1] + 1]
    k = np.searchsorted(starts, line_start)
    has = k < len(starts)
    key = np.zeros(len(ends), np.int64)
    key[has] = starts[k[has]]
    has &= key <= ends
    at1 = np.minimum(key + 1, len(c) - 1)
    at2 = np.minimum(key + 2, len(c) - 1)
    first_byte, second = c[key], c[at1]
    space1, space2 = ws[at1] | (key + 1 >= len(c)), ws[at2] | (key + 2 >= len(c))
    chosen = {"v": has & (first_byte == ord("v")) & space1,
              "vn": has & (first_byte == ord("v")) & (second == ord("n")) & space2,
              "f": has & (first_byte == ord("f")) & space1}
    for kind, mine in chosen.items():
        if not mine.any():
            continue
        rows = np.flatnonzero(mine)
        # each body: from the byte after the keyword to the line's newline, included
        text = c[_spans(len(c), key[rows] + len(kind), ends[rows] + 1)]
        lines = rows + line0 + 1
        kinds[kind].lines.add(lines)
        if kind == "f":
            _corners(name, text, lines, kinds[kind])
        else:
            _vectors(name, text, lines, kind, kinds[kind])
    return len(ends)


def _no_numbers(name: str, nums, lines: np.ndarray, kind: str) -> None:
    """Raise when a gathered line held no numbers (every line must)."""
    if len(nums.counts) != len(lines):
        i = int(nums.blank[0]) if len(nums.blank) else len(nums.counts)
        raise _err(name, f"line {int(lines[i])}: a '{kind}' line without numbers")


def _vectors(name: str, text: np.ndarray, lines: np.ndarray, kind: str, store: _Lines) -> None:
    what = "vertex coordinates" if kind == "v" else "vertex normals"
    nums = _numbers(name, text.tobytes(), what=what, file_lines=lines)
    _no_numbers(name, nums, lines, kind)
    store.counts.add(nums.counts)
    store.values.add(nums.values)


def _corners(name: str, text: np.ndarray, lines: np.ndarray, store: _Lines) -> None:
    """The vertex index of each corner (and, where every corner of the piece has one, its
    normal index); the corner counts per line."""
    ws = _WS_LUT[text]
    n = len(text)
    token = ~ws
    token[1:] &= ws[:-1]
    starts = np.flatnonzero(token)
    last = ~ws
    last[:-1] &= ws[1:]
    stops = np.flatnonzero(last) + 1  # one past each token's last byte
    del token, last
    ends = _line_ends(text == 10)
    corners = np.diff(np.searchsorted(starts, ends, side="right"), prepend=0)
    store.counts.add(corners)
    if not len(starts):
        return
    slashes = np.flatnonzero(text == ord("/"))
    first = np.searchsorted(slashes, starts)
    fields = np.searchsorted(slashes, stops) - first  # slashes in each token
    if fields.max() > 2:
        t = int(np.argmax(fields > 2))
        line = int(lines[np.searchsorted(np.cumsum(corners), t, side="right")])
        raise _err(name, f"line {line}: malformed face corner (more than 3 fields)")
    padded = np.r_[slashes, n, n]
    # field 0: up to the first slash; field 2: after the second slash
    field0 = _spans(n, starts, np.where(fields > 0, padded[first], stops))
    two = fields == 2
    field2 = _spans(n, padded[first[two] + 1] + 1, stops[two])
    blank = np.uint8(32)
    vertex = _numbers(name, np.where(ws | field0, text, blank).tobytes(),
                      what="faces", file_lines=lines)
    per_line = np.zeros(len(corners), np.int64)
    full = np.ones(len(corners), bool)
    full[vertex.blank[vertex.blank < len(corners)]] = False
    per_line[full] = vertex.counts[: int(full.sum())]
    wrong = per_line != corners
    if wrong.any():
        i = int(np.argmax(wrong))
        raise _err(name, f"line {int(lines[i])}: malformed face corner (without a vertex index)")
    store.values.add(vertex.values)
    if store.all_normals:
        normal = _numbers(name, np.where(ws | field2, text, blank).tobytes(),
                          what="face normal indices", file_lines=lines)
        if len(normal.values) == len(vertex.values):
            store.normals.add(normal.values)
        else:
            store.all_normals = False


def _read_obj(name: str, data: bytes, allow_empty: bool) -> Mesh:
    if data.find(b"\0") >= 0:
        raise _err(name, "not a text OBJ file (it holds NUL bytes)")
    kinds = {kind: _Lines() for kind in _KEYWORDS}
    line0 = 0
    for lo, hi in _line_chunks(data, 0, len(data)):
        if data[hi - 1] != ord("\n"):  # the last line: give it its newline
            piece, lo, hi = bytes(data[lo:hi]) + b"\n", 0, hi - lo + 1
        else:
            piece = data
        line0 += _split(name, piece, lo, hi, line0, kinds)
    v, vn, f = kinds["v"], kinds["vn"], kinds["f"]
    v_lines = v.lines.array()
    if not len(v_lines):
        raise _err(name, "OBJ file has no vertices ('v' lines)")
    widths = v.counts.array()
    bad = ~np.isin(widths, _V_WIDTHS)
    if bad.any():
        i = int(np.argmax(bad))
        raise _err(name, f"line {int(v_lines[i])}: a vertex has {int(widths[i])} numbers "
                   "(expected x y z, optionally w, then optionally r g b)")
    values = v.values.array()
    nv = len(v_lines)
    vertex_data: dict[str, np.ndarray] = {}
    if np.all(widths == widths[0]):
        table = values.reshape(nv, int(widths[0]))
        vertices = table if table.shape[1] == 3 else np.ascontiguousarray(table[:, :3])
        if table.shape[1] == 6:  # 'v x y z r g b' (colour extension)
            vertex_data["colors"] = _colors(table[:, 3:6], False)
    else:
        first = np.cumsum(widths) - widths
        vertices = values[first[:, None] + np.arange(3)]
    del values
    vn_lines = vn.lines.array()
    normals = None
    if len(vn_lines):
        nwidths = vn.counts.array()
        bad = nwidths != 3
        if bad.any():
            i = int(np.argmax(bad))
            raise _err(name, f"line {int(vn_lines[i])}: a normal has {int(nwidths[i])} "
                       "numbers (expected 3)")
        normals = vn.values.array().reshape(-1, 3)
    f_lines = f.lines.array()
    counts = f.counts.array()
    if counts.size and counts.min() < 3:
        j = int(np.argmax(counts < 3))
        raise _err(name, f"line {int(f_lines[j])}: face has {int(counts[j])} vertices "
                   "(a face needs at least 3)")
    faces = (f_lines, counts)
    iv = _indices(name, f.values.array(), faces, v_lines, "vertex")
    if normals is not None and iv.size and f.all_normals:
        inn = _indices(name, f.normals.array(), faces, vn_lines, "normal", strict=False)
        if inn is not None:
            assigned = np.full(nv, -1, np.int64)
            assigned[iv] = inn
            if np.all(assigned[iv] == inn) and np.all(assigned >= 0):
                vertex_data["normals"] = normals[assigned]
    elif normals is not None and len(normals) == nv and not iv.size:
        vertex_data["normals"] = normals
    return _finish(name, vertices, _fan(counts, iv), vertex_data, allow_empty)


def _indices(name: str, values: np.ndarray, faces: tuple[np.ndarray, np.ndarray],
             defined: np.ndarray, what: str, strict: bool = True) -> np.ndarray | None:
    """0-based indices from OBJ's 1-based (or, when negative, relative) ones; `faces` is the
    face lines' numbers and corner counts, `defined` the line numbers of the vertices (or
    normals). A bad index raises with `strict`, else gives None."""
    if not values.size:
        return values.astype(np.int64)
    f_lines, counts = faces

    def line_of(corner: int) -> int:
        return int(f_lines[np.searchsorted(np.cumsum(counts), corner, side="right")])

    def refuse(mask: np.ndarray, problem) -> None:
        i = int(np.argmax(mask))
        raise _err(name, f"line {line_of(i)}: {problem(i)}")

    checks = [
        (lambda: ~(np.isfinite(values) & (values == np.round(values))),
         lambda i: f"malformed face corner ({what} index {values[i]:g} is not an integer)"),
        (lambda: np.abs(values) >= 2.0 ** 62,
         lambda i: f"face corner {what} index {values[i]:.6g} is out of range"),
        (lambda: values == 0, lambda i: f"{what} index 0 (OBJ indices start at 1)"),
    ]
    for test, problem in checks:
        mask = test()
        if mask.any():
            if not strict:
                return None
            refuse(mask, problem)
    index = _to_index(name, values, "faces")
    if (index < 0).any():  # relative: count back from what is defined before the face's line
        before = np.repeat(np.searchsorted(defined, f_lines), counts)
        out = np.where(index < 0, before + index, index - 1)
        outside = np.where(index < 0, out < 0, out >= len(defined))
    else:
        before, out = None, index - 1
        outside = out >= len(defined)
    if outside.any():
        if not strict:
            return None
        many = {"vertex": "vertices", "normal": "normals"}[what]
        refuse(outside, lambda i: (
            f"face refers to {what} {int(index[i])}, but "
            + (f"only {int(before[i])} {many} are defined before it" if index[i] < 0
               else f"the file has only {len(defined)} {many}")))
    return out
