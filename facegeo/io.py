"""Reading and writing meshes.

`read_mesh` reads PLY, OBJ, OFF, STL, legacy VTK polydata, FRGC ``.abs`` and
Bosphorus ``.bnt`` files into a `facegeo.mesh.Mesh`; `write_mesh` writes PLY.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from facegeo.mesh import Mesh


def write_mesh(path: str | os.PathLike, mesh: Mesh) -> None:
    """Write `mesh` as a binary little-endian PLY, atomically and byte-deterministically.

    Vertices are written as doubles, triangles as int32 index lists. Per-vertex
    ``normals`` (n, 3) and ``colors`` (n, 3; uint8, or floats in [0, 1]) are written
    when present.

    Parameters
    ----------
    path : path-like
        Destination ``.ply`` file. Written to a temporary file beside it, then renamed.
    mesh : Mesh
    """
    path = Path(path)
    n, m = mesh.n_vertices, mesh.n_triangles
    fields = [("x", "<f8"), ("y", "<f8"), ("z", "<f8")]
    props = ["property double x", "property double y", "property double z"]
    columns = [mesh.vertices]
    normals = mesh.vertex_data.get("normals")
    if normals is not None:
        fields += [("nx", "<f8"), ("ny", "<f8"), ("nz", "<f8")]
        props += ["property double nx", "property double ny", "property double nz"]
        columns.append(np.asarray(normals, dtype=np.float64))
    colors = mesh.vertex_data.get("colors")
    if colors is not None:
        colors = np.asarray(colors)
        if np.issubdtype(colors.dtype, np.floating):
            colors = np.clip(np.round(colors * 255.0), 0, 255)
        colors = colors.astype(np.uint8)
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
        props += ["property uchar red", "property uchar green", "property uchar blue"]
    vertex_records = np.empty(n, dtype=fields)
    names = [f[0] for f in fields]
    stacked = np.concatenate(columns, axis=1) if columns else np.empty((n, 0))
    for i, name in enumerate(names[: stacked.shape[1]]):
        vertex_records[name] = stacked[:, i]
    if colors is not None:
        for i, name in enumerate(("red", "green", "blue")):
            vertex_records[name] = colors[:, i]
    face_records = np.empty(m, dtype=[("count", "u1"), ("index", "<i4", (3,))])
    face_records["count"] = 3
    face_records["index"] = mesh.triangles
    header = "\n".join(
        ["ply", "format binary_little_endian 1.0", "comment written by facegeo",
         f"element vertex {n}", *props,
         f"element face {m}", "property list uchar int vertex_indices", "end_header"]) + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(header.encode("ascii"))
            fh.write(vertex_records.tobytes())
            fh.write(face_records.tobytes())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
