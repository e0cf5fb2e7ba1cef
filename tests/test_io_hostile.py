"""Hostile and broken mesh files: every reader checks the values per record and the size of
the data against the header, refuses what does not agree with a facegeo error naming the
file, and never holds much more than `max_bytes` for a file, compressed or not."""

from __future__ import annotations

import gzip
import struct
import tracemalloc
import zlib

import numpy as np
import pytest

from facegeo.core.errors import FacegeoError, MeshReadError
from facegeo.core.tolerances import MAX_MESH_BYTES
from facegeo.io.meshes import read_mesh, write_mesh

TRI = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
PLY_HEAD = ("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
            "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
            "end_header\n")


def _read(tmp_path, name: str, data: bytes, **kw):
    path = tmp_path / name
    path.write_bytes(data)
    return read_mesh(path, **kw)


def _refused(tmp_path, name: str, data: bytes, pattern: str, **kw) -> str:
    with pytest.raises(MeshReadError) as err:
        _read(tmp_path, name, data, **kw)
    message = str(err.value)
    assert message.startswith(str(tmp_path / name) + ": ") and "\n" not in message, message
    assert __import__("re").search(pattern, message), message
    return message


# --------------------------------------------------------------------------- silently wrong

@pytest.mark.parametrize("lines", [b"v 0 0\nv 1 0 0 1\nv 0 1 0\n", b"v 0 0\nv 1  0 0 1\nv 0 1 0\n",
                                   b"v 0 0 0\nv 1 0 0 1 2\nv 0 1 0\n"])
def test_obj_ragged_vertex_lines_are_refused(tmp_path, lines):
    # 2 + 4 + 3 numbers: 9, as many as 3 vertices of 3, read shifted before
    _refused(tmp_path, "r.obj", lines + b"f 1 2 3\n", r"line [12]: a vertex has [25] numbers")


def test_obj_vertex_with_w_or_colours_reads_its_own_coordinates(tmp_path):
    mesh = _read(tmp_path, "w.obj", b"v 0 0 0 1\nv 1 0 0\nv 0 1 0 0.5 0.5 0.5\nf 1 2 3\n")
    np.testing.assert_array_equal(mesh.vertices, TRI)


def test_ply_ascii_ragged_records_and_trailing_numbers_are_refused(tmp_path):
    _refused(tmp_path, "r.ply", PLY_HEAD.encode() + b"0 0\n1 0 0 1\n0 1 0\n3 0 1 2\n",
             r"line 10: record 0 of element 'vertex' has 2 values, its properties take 3")
    _refused(tmp_path, "t.ply", PLY_HEAD.encode() + b"0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n7 7 7\n",
             r"line 14: numbers after the last element the header announces")
    _refused(tmp_path, "f.ply", PLY_HEAD.encode() + b"0 0 0\n1 0 0\n0 1 0\n3 0 1 2 2\n",
             r"line 13: record 0 of element 'face' has 5 values, its properties take 4")
    _refused(tmp_path, "l.ply", PLY_HEAD.encode() + b"0 0 0\n1 0 0\n0 1 0\n4 0 1 2\n",
             r"announces 4 values in list 'vertex_indices' but holds only 4 values")
    # blank lines and any whitespace between the records are fine
    mesh = _read(tmp_path, "ok.ply", PLY_HEAD.encode() + b"\n0 0 0\r\n1\t0 0\n\n0 1 0\n3 0 1 2")
    np.testing.assert_array_equal(mesh.vertices, TRI)


def test_binary_ply_with_bytes_after_its_elements_is_refused(tmp_path):
    write_mesh(tmp_path / "b.ply", __import__("facegeo.mesh.base", fromlist=["Mesh"]).Mesh(
        TRI, [[0, 1, 2]]))
    data = (tmp_path / "b.ply").read_bytes()
    _refused(tmp_path, "x.ply", data + b"\0\0\0\0", r"4 bytes after the last element")
    _refused(tmp_path, "y.ply", data[:-1], r"truncated")


def _stl(corners, count=None):
    data = b"x".ljust(80, b"\0") + struct.pack("<I", len(corners) if count is None else count)
    for tri in corners:
        data += np.zeros(3, "<f4").tobytes() + np.asarray(tri, "<f4").tobytes() + b"\0\0"
    return data


def test_binary_stl_whose_count_disagrees_with_its_size_is_refused(tmp_path):
    two = [TRI, TRI + [0, 0, 1]]
    assert _read(tmp_path, "ok.stl", _stl(two)).n_triangles == 2
    # a header count smaller than the records read only the first triangles before
    _refused(tmp_path, "s.stl", _stl(two, count=1), r"50 bytes after the 1 triangles")
    _refused(tmp_path, "l.stl", _stl(two, count=3), r"truncated binary STL.*announces 3")
    # a binary file whose 80-byte header starts with "solid" still reads as binary
    data = b"solid by a CAD tool".ljust(80, b"\0") + _stl(two)[80:]
    assert _read(tmp_path, "cad.stl", data).n_triangles == 2


def test_ascii_stl_must_be_complete_facets(tmp_path):
    facet = ("facet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\n"
             "endloop\nendfacet\n")
    ok = f"solid a\n{facet}{facet}endsolid a\n"
    assert _read(tmp_path, "ok.stl", ok.encode()).n_triangles == 2
    _refused(tmp_path, "v.stl", ok.replace("vertex 1 0 0\n", "vertex 1 0 0 1\n", 1).encode(),
             r"line 2: 'facet normal 0 0 1' is not part of a complete")
    _refused(tmp_path, "m.stl", ok.replace("vertex 0 1 0\n", "", 1).encode(),
             r"is not part of a complete")
    _refused(tmp_path, "n.stl", ok.replace("vertex 1 0 0", "vertex 1 zero 0", 1).encode(),
             r"line 2: .*not part of a complete")
    _refused(tmp_path, "e.stl", ok.replace("endsolid a\n", "").encode(), r"no 'endsolid'")


def test_off_counts_and_records_must_agree(tmp_path):
    good = b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"
    assert _read(tmp_path, "ok.off", good).n_triangles == 1
    _refused(tmp_path, "t.off", good + b"3 0 1 2\n", r"line 7: numbers after the 3 vertices")
    _refused(tmp_path, "r.off", good.replace(b"1 0 0\n", b"1 0 0 1\n"),
             r"line 4: vertex 1 has 4 values, expected 3")
    _refused(tmp_path, "f.off", good.replace(b"3 0 1 2", b"3 0 1 2 7 7"),
             r"line 6: face 0 has 2 values after its 3 vertex indices")
    # a face colour (1, 3 or 4 numbers) and comments anywhere are fine
    mesh = _read(tmp_path, "c.off", b"# x\nOFF # y\n3 1 0\n0 0 0\n1 0 0 # z\n0 1 0\n"
                                    b"3 0 1 2 255 0 0\n")
    np.testing.assert_array_equal(mesh.vertices, TRI)


def test_bnt_with_bytes_after_its_grids_is_refused(tmp_path):
    rows, cols = 2, 3
    head = struct.pack("<HHdH", rows, cols, -1e6, 0) + struct.pack("<I", 5 * rows * cols)
    grids = np.zeros(5 * rows * cols, "<f8").tobytes()
    _refused(tmp_path, "x.bnt", head + grids + b"\0" * 8, r"8 bytes after the 30 float64 values")


# --------------------------------------------------------------------------- raw errors

@pytest.mark.parametrize("name, data, pattern", [
    ("c.off", b"# only a comment\n", r"not an OFF file \(no 'OFF' keyword"),
    ("c2.off", b"", r"file is empty"),
    ("f.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2/ /3\n", r"line 4: malformed face corner"),
    ("g.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2/1/1/1 3\n", r"line 4: .*more than 3 fields"),
    ("h.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2.5 3\n", r"line 4: .*not an integer"),
    ("i.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -9\n", r"only 3 vertices are defined"),
    ("j.obj", b"v 0 0 0\nv 1 0 0\nvn 0 0\nf 1 2 1\n", r"line 3: a normal has 2 numbers"),
    ("k.obj", b"v\n", r"line 1: a 'v' line without numbers"),
    ("l.ply", PLY_HEAD.replace("list uchar int", "list float int").encode(),
     r"counts its values with 'float', not an integer type"),
    ("m.ply", PLY_HEAD.replace("property float x", "property list uchar float x").encode()
     + b"1 0 0 0\n1 1 0 0\n1 0 1 0\n3 0 1 2\n", r"vertex property 'x' is a list"),
])
def test_odd_files_raise_facegeo_errors(tmp_path, name, data, pattern):
    _refused(tmp_path, name, data, pattern)


def test_obj_corner_with_texture_and_extra_spaces_reads(tmp_path):
    mesh = _read(tmp_path, "f.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1  2/1 3\n")
    assert mesh.triangles.tolist() == [[0, 1, 2]]


def _binary_ply(count_type: str, count: bytes) -> bytes:
    head = PLY_HEAD.replace("ascii", "binary_little_endian").replace("uchar", count_type)
    return (head.encode() + np.asarray(TRI, "<f4").tobytes() + count
            + struct.pack("<3i", 0, 1, 2))


@pytest.mark.parametrize("count_type, count, pattern", [
    ("char", struct.pack("<b", -1), r"negative list length -1 in element 'face', record 0"),
    ("int", struct.pack("<i", -5), r"negative list length -5"),
    ("uint", struct.pack("<I", 2 ** 31), r"announces 2147483648 values; the file ends"),
    ("uint", struct.pack("<I", 2 ** 32 - 1), r"announces 4294967295 values"),
    ("uchar", struct.pack("<B", 200), r"announces 200 values"),
])
def test_binary_ply_list_counts_out_of_range(tmp_path, count_type, count, pattern):
    assert _read(tmp_path, "ok.ply", _binary_ply(count_type, count[:0] + struct.pack(
        {"char": "<b", "int": "<i", "uint": "<I", "uchar": "<B"}[count_type], 3))).n_triangles == 1
    _refused(tmp_path, "x.ply", _binary_ply(count_type, count), pattern)


def test_vtk_grey_colour_scalars_read_and_write(tmp_path):
    head = (b"# vtk DataFile Version 3.0\nx\nASCII\nDATASET POLYDATA\nPOINTS 3 float\n"
            b"0 0 0 1 0 0 0 1 0\nPOLYGONS 1 4\n3 0 1 2\nPOINT_DATA 3\n")
    mesh = _read(tmp_path, "c.vtk", head + b"COLOR_SCALARS c 1\n0.5\n0.25\n1\n")
    np.testing.assert_array_equal(mesh.vertex_data["colors"],
                                  [[0.5] * 3, [0.25] * 3, [1.0] * 3])
    write_mesh(tmp_path / "out.ply", mesh)  # raised IndexError before
    again = read_mesh(tmp_path / "out.ply")
    assert again.vertex_data["colors"].tolist() == [[128] * 3, [64] * 3, [255] * 3]
    for ncomp in (0, 5):
        _refused(tmp_path, f"c{ncomp}.vtk", head + f"COLOR_SCALARS c {ncomp}\n".encode()
                 + b"1 " * 3 * max(ncomp, 1) + b"\n", rf"has {ncomp} components")
    _refused(tmp_path, "s.vtk", head + b"SCALARS q float 0\nLOOKUP_TABLE default\n",
             r"SCALARS q has 0 components")


# --------------------------------------------------------------------------- memory

def _peak_mib(function) -> float:
    """Peak of the memory traced (Python and numpy allocations) while `function` runs."""
    tracemalloc.start()
    try:
        function()
    except FacegeoError:
        pass
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / 2 ** 20


def _gzip_stream(path, header: bytes, line: bytes, size: int, level: int = 6) -> None:
    """Write a gzip file of `header` then `line` repeated to `size` bytes, in steps."""
    block = line * (2 ** 20 // len(line))
    with gzip.open(path, "wb", compresslevel=level) as fh:
        fh.write(header)
        for _ in range(size // len(block)):
            fh.write(block)


@pytest.mark.parametrize("content", ["zeros", "ascii_ply"])
def test_gzip_bombs_are_refused_within_the_limit(tmp_path, content):
    path = tmp_path / "bomb.ply.gz"
    if content == "zeros":
        _gzip_stream(path, b"", b"\0" * 1024, 64 * 2 ** 20)
    else:
        head = PLY_HEAD.replace("element vertex 3", "element vertex 11184810").encode()
        _gzip_stream(path, head, b"0 0 0\n", 64 * 2 ** 20)
    assert path.stat().st_size < 2 ** 20  # a small file ...
    limit = 8 * 2 ** 20
    with pytest.raises(MeshReadError, match=r"bomb\.ply\.gz: decompresses to more than 8\.0 MiB"):
        read_mesh(path, max_bytes=limit)
    peak = _peak_mib(lambda: read_mesh(path, max_bytes=limit))
    assert peak < 3 * limit / 2 ** 20, peak  # ... never held whole (64 MiB)
    assert MAX_MESH_BYTES == 256 * 2 ** 20


def test_files_past_the_limit_are_refused_before_they_are_read(tmp_path):
    data = PLY_HEAD.encode() + b"0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"
    _refused(tmp_path, "big.ply", data, r"the file is 0\.0 MiB, more than the 0\.0 MiB",
             max_bytes=len(data) - 1)
    assert _read(tmp_path, "fits.ply", data, max_bytes=len(data)).n_triangles == 1
    _refused(tmp_path, "big.ply.gz", gzip.compress(data), r"decompresses to more than",
             max_bytes=len(data) - 1)


def test_gzip_corruption_is_refused(tmp_path):
    data = gzip.compress(PLY_HEAD.encode() + b"0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", mtime=0)
    assert _read(tmp_path, "ok.ply.gz", data).n_triangles == 1
    assert _read(tmp_path, "two.ply.gz", gzip.compress(data[:0]) + data + b"\0" * 8
                 ).n_triangles == 1  # members and zero padding, as gzip allows
    flipped = bytearray(data)
    flipped[len(data) // 2] ^= 0x20
    _refused(tmp_path, "f.ply.gz", bytes(flipped), r"not a valid gzip file|truncated")
    _refused(tmp_path, "t.ply.gz", data[:-5], r"truncated gzip file|not a valid gzip")
    _refused(tmp_path, "j.ply.gz", data + b"junk", r"4 bytes of other data after")
    raw = zlib.compress(b"ply\n")
    _refused(tmp_path, "z.ply.gz", raw, r"not a valid gzip file")


def test_ascii_parsing_holds_a_few_times_the_text(tmp_path):
    """The densest text (one-digit numbers, 2 bytes each, 8 as float64): the file, the values
    of one element at a time and the mesh, never the whole text turned into Python objects."""
    import pandas  # noqa: F401  (imported before measuring, as in a workflow job)

    n = 400_000
    body = b"0 0 1\n" * n + b"3 0 1 2\n" * (n // 2)
    head = PLY_HEAD.replace("vertex 3", f"vertex {n}").replace("face 1", f"face {n // 2}")
    path = tmp_path / "dense.ply"
    path.write_bytes(head.encode() + body)
    read_mesh(path)
    size = path.stat().st_size / 2 ** 20
    peak = _peak_mib(lambda: read_mesh(path))
    numbers = (3 * n + 4 * (n // 2)) * 8 / 2 ** 20
    assert peak < size + 1.5 * numbers + 8, (peak, size, numbers)


@pytest.mark.skipif(not __import__("os").environ.get("FACEGEO_SLOW"),
                    reason="slow: set FACEGEO_SLOW=1")
@pytest.mark.parametrize("content", ["zeros", "ascii_ply"])
def test_gigabyte_gzip_bombs_are_refused_at_the_default_limit(tmp_path, content):
    """The sizes of the report: a ~1 MB gzip of 1 GiB, at the default max_bytes (256 MiB),
    under an address-space limit of 600 MiB above what the process holds."""
    from test_io_properties import memory_limit

    path = tmp_path / "bomb.ply.gz"
    head = b"" if content == "zeros" else PLY_HEAD.replace(
        "element vertex 3", f"element vertex {2 ** 30 // 6}").encode()
    _gzip_stream(path, head, b"\0" * 1024 if content == "zeros" else b"0 0 0\n", 2 ** 30,
                 level=9)
    assert path.stat().st_size < 5 * 2 ** 20
    with memory_limit(extra=600 * 2 ** 20):
        with pytest.raises(MeshReadError, match=r"decompresses to more than 256\.0 MiB"):
            read_mesh(path)
