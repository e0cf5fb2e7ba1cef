"""Interactive 3D views of faces for the HTML report (plotly, offline).

Each function takes arrays and returns a plotly figure as a plain dict (``{"data", "layout",
"frames"}``), ready for `view_html`. The report embeds plotly.js once (`plotly_js`, the
bundle shipped inside the `plotly` package, MIT licence), so a report opens with no network.

- `scan_view`: a scan's surface with its level curves drawn on it, coloured by level;
- `geodesic_view`: the surfaces along a geodesic in the face space, with a slider over ``t``
  (one frame per time; the frames change only the vertex coordinates);
- `means_view`: samples side by side with their Karcher mean beside them.

Views look at the canonical frame of docs/method.md from the front (+z towards the viewer, +y up);
drag to turn, scroll to zoom. Coordinates are stored as float32 (0.01 mm is far below what a
screen shows) and triangle indices in the smallest unsigned type that holds them, which keeps
a report of the default run to a few MB.
"""

from __future__ import annotations

import html
import json
from collections.abc import Sequence
from typing import Any

import numpy as np

from facegeo.core.errors import ReportError

#: Times (in [0, 1]) at which the report's geodesic view shows the path (its slider), and the
#: refinement of the surfaces the views show (`facegeo.viz.surfaces.curve_surface`).
GEODESIC_VIEW_TIMES = tuple(float(t) for t in np.linspace(0.0, 1.0, 11))
VIEW_REFINE = 2
#: Skin colour of the surfaces and the colour of Karcher means.
SKIN = "#d9c2ab"
MEAN_COLOUR = "#9fb8dc"
#: Mesh lighting (plotly's Mesh3d.lighting): smooth (Gouraud) shading with a soft highlight.
LIGHTING = {"ambient": 0.3, "diffuse": 0.85, "specular": 0.12, "roughness": 0.6,
            "fresnel": 0.1}
LIGHT_POSITION = {"x": -1500, "y": 2500, "z": 4000}
#: Camera looking at the canonical frame from the front.
FRONT_CAMERA = {"eye": {"x": 0.0, "y": 0.0, "z": 1.9}, "up": {"x": 0.0, "y": 1.0, "z": 0.0},
                "center": {"x": 0.0, "y": 0.0, "z": 0.0}}
#: Curves are drawn this far (mm) off the surface, along its normal, so the surface does not
#: hide half of each curve.
CURVE_LIFT = 0.4


def _mesh_arrays(mesh, name: str) -> tuple[np.ndarray, np.ndarray]:
    if hasattr(mesh, "vertices") and hasattr(mesh, "triangles"):
        v, t = mesh.vertices, mesh.triangles
    else:
        try:
            v, t = mesh[0], mesh[1]
        except (TypeError, IndexError, KeyError):
            raise ReportError(f"{name}: expected (vertices, triangles) or a Mesh") from None
    v = np.asarray(v, dtype=np.float64)
    t = np.asarray(t)
    if v.ndim != 2 or v.shape[1] != 3 or t.ndim != 2 or t.shape[1] != 3 or len(t) == 0:
        raise ReportError(f"{name}: vertices must be (n, 3) and triangles (m >= 1, 3), "
                          f"got {v.shape} and {t.shape}")
    if not np.isfinite(v).all():
        raise ReportError(f"{name}: vertices are not all finite")
    if t.min() < 0 or t.max() >= len(v):
        raise ReportError(f"{name}: triangle index out of range")
    return v, t.astype(np.int64)


def _index_dtype(n: int):
    return np.uint16 if n < 2 ** 16 else np.uint32


def _b64(array: np.ndarray) -> dict[str, str]:
    """A plotly.js typed-array spec (``{"dtype", "bdata"}``, little-endian)."""
    import base64

    codes = {np.dtype(np.float32): "f4", np.dtype(np.float64): "f8",
             np.dtype(np.uint16): "u2", np.dtype(np.uint32): "u4", np.dtype(np.int32): "i4"}
    a = np.ascontiguousarray(array)
    dtype = a.dtype.newbyteorder("<")
    return {"dtype": codes[np.dtype(a.dtype)],
            "bdata": base64.b64encode(a.astype(dtype).tobytes()).decode("ascii")}


def _coords(v: np.ndarray) -> dict[str, Any]:
    v32 = v.astype(np.float32)
    return {"x": _b64(v32[:, 0]), "y": _b64(v32[:, 1]), "z": _b64(v32[:, 2])}


def mesh_trace(mesh, colour: str = SKIN, name: str = "surface",
               offset: Sequence[float] = (0.0, 0.0, 0.0)) -> dict[str, Any]:
    """A plotly Mesh3d trace of a triangle mesh (smooth shading).

    Parameters
    ----------
    mesh : Mesh or (vertices (n, 3) float mm, triangles (m, 3) int)
    colour : CSS colour
    name : str
        Shown on hover and in error messages.
    offset : (3,) float, mm
        Added to every vertex (to place meshes side by side).
    """
    v, t = _mesh_arrays(mesh, name)
    v = v + np.asarray(offset, dtype=np.float64)
    idx = t.astype(_index_dtype(len(v)))
    return {"type": "mesh3d", **_coords(v), "i": _b64(idx[:, 0]), "j": _b64(idx[:, 1]),
            "k": _b64(idx[:, 2]), "color": colour, "flatshading": False,
            "lighting": dict(LIGHTING), "lightposition": dict(LIGHT_POSITION),
            "name": name, "hoverinfo": "name", "showscale": False}


def _layout(title: str, height: int = 560, **scene) -> dict[str, Any]:
    return {
        "title": {"text": html.escape(title), "font": {"size": 14}},
        "height": height, "margin": {"l": 0, "r": 0, "t": 40, "b": 10},
        "paper_bgcolor": "#ffffff", "showlegend": False,
        "scene": {"aspectmode": "data", "camera": FRONT_CAMERA,
                  "xaxis": {"visible": False}, "yaxis": {"visible": False},
                  "zaxis": {"visible": False}, "bgcolor": "#f4f4f4", **scene},
    }


def scan_view(mesh, curves: np.ndarray, levels: Sequence[float] | None = None,
              title: str = "Scan and its level curves") -> dict[str, Any]:
    """A scan's surface with its level curves on it.

    Parameters
    ----------
    mesh : Mesh or (vertices (n, 3), triangles (m, 3))
        The scan in the frame of `curves` (e.g. its canonical-frame mesh), mm.
    curves : (K, N, 3) float, mm
        Closed level curves, drawn closed and coloured by level.
    levels : (K,) float, mm, optional
        The curves' levels (hover text).
    title : str

    Returns
    -------
    dict
        A plotly figure: the surface trace, then one line trace per curve.
    """
    v, t = _mesh_arrays(mesh, "scan view")
    pts = np.asarray(curves, dtype=np.float64)
    if pts.ndim != 3 or pts.shape[2] != 3 or pts.shape[0] == 0:
        raise ReportError(f"scan view: curves must have shape (K, N, 3), got {pts.shape}")
    if not np.isfinite(pts).all():
        raise ReportError("scan view: curve points are not all finite")
    k_levels, n = pts.shape[:2]
    lam = np.arange(1, k_levels + 1, dtype=np.float64) if levels is None else \
        np.asarray(levels, dtype=np.float64)
    if lam.shape != (k_levels,):
        raise ReportError(f"scan view: {k_levels} curves but levels of shape {lam.shape}")
    from scipy.spatial import cKDTree

    from facegeo.mesh.topology import vertex_normals

    normals = vertex_normals(v, t)
    _, nearest = cKDTree(v).query(pts.reshape(-1, 3))
    lifted = pts + CURVE_LIFT * normals[nearest].reshape(pts.shape)
    colours = _level_colours(k_levels)
    lines = []
    for k in range(k_levels):
        c = np.concatenate([lifted[k], lifted[k][:1]]).round(3)
        lines.append({"type": "scatter3d", "mode": "lines", "x": c[:, 0].tolist(),
                      "y": c[:, 1].tolist(), "z": c[:, 2].tolist(),
                      "line": {"width": 4, "color": colours[k]},
                      "name": f"level {lam[k]:g} mm", "hoverinfo": "name"})
    return {"data": [mesh_trace((v, t), name="scan"), *lines], "layout": _layout(title)}


def _level_colours(k: int) -> list[str]:
    """`k` CSS colours from dark blue (first level) to orange (last), readable on skin."""
    from matplotlib import colormaps

    rgba = colormaps["plasma"](np.linspace(0.0, 0.8, k) if k > 1 else [0.0])
    return ["#%02x%02x%02x" % tuple(int(round(255 * c)) for c in col[:3]) for col in rgba]


def geodesic_view(surfaces: Sequence, times: Sequence[float],
                  title: str = "Geodesic path") -> dict[str, Any]:
    """Surfaces along a geodesic, one at a time, with a slider over ``t``.

    Parameters
    ----------
    surfaces : sequence of (vertices (n, 3), triangles (m, 3))
        The surface at each time; all with the same triangles (as `facegeo.viz.figures.
        curve_surface` gives for faces of one K and N).
    times : (len(surfaces),) float
        The times, in [0, 1].
    title : str

    Returns
    -------
    dict
        A plotly figure with one frame per time and a slider that shows it.
    """
    if len(surfaces) < 2:
        raise ReportError(f"geodesic view: needs at least 2 surfaces, got {len(surfaces)}")
    times = [float(x) for x in times]
    if len(times) != len(surfaces):
        raise ReportError(f"geodesic view: {len(surfaces)} surfaces but {len(times)} times")
    meshes = [_mesh_arrays(s, f"geodesic view surface {k}") for k, s in enumerate(surfaces)]
    tri = meshes[0][1]
    for k, (v, t) in enumerate(meshes):
        if v.shape != meshes[0][0].shape or not np.array_equal(t, tri):
            raise ReportError(f"geodesic view: surface {k} does not share surface 0's "
                              "triangles")
    first = mesh_trace(meshes[0], name=f"t = {times[0]:.2f}")
    frames, steps = [], []
    for k, ((v, _), t) in enumerate(zip(meshes, times)):
        label = f"{t:.2f}"
        frames.append({"name": label, "data": [{"type": "mesh3d", **_coords(v),
                                                 "name": f"t = {label}"}], "traces": [0]})
        steps.append({"label": label, "method": "animate",
                      "args": [[label], {"mode": "immediate", "frame": {"duration": 0,
                                                                        "redraw": True},
                                         "transition": {"duration": 0}}]})
    # the same ranges at every time, so that the camera does not jump between frames
    allv = np.concatenate([v for v, _ in meshes])
    lo, hi = allv.min(axis=0), allv.max(axis=0)
    pad = 0.05 * float((hi - lo).max())
    ranges = {f"{a}axis": {"visible": False, "range": [float(lo[i] - pad), float(hi[i] + pad)],
                           "autorange": False} for i, a in enumerate("xyz")}
    layout = _layout(title, height=660, **ranges)
    layout["margin"]["b"] = 90
    layout["scene"]["camera"] = {**FRONT_CAMERA, "eye": {"x": 0.0, "y": 0.0, "z": 1.45}}
    layout["scene"]["aspectmode"] = "manual"
    span = hi - lo + 2 * pad
    layout["scene"]["aspectratio"] = {a: float(span[i] / span.max()) for i, a in
                                      enumerate("xyz")}
    layout["sliders"] = [{"active": 0, "steps": steps, "x": 0.05, "len": 0.9, "y": 0.0,
                          "yanchor": "top",
                          "currentvalue": {"prefix": "t = ", "font": {"size": 13}},
                          "pad": {"t": 10}}]
    return {"data": [first], "layout": layout, "frames": frames}


def means_view(samples: Sequence, mean, titles: Sequence[str] | None = None,
               title: str = "Karcher mean and its samples") -> dict[str, Any]:
    """Samples side by side, then their Karcher mean (in another colour).

    Parameters
    ----------
    samples : sequence of (vertices (n, 3), triangles (m, 3))
    mean : (vertices (n, 3), triangles (m, 3))
    titles : sequence of str, optional
        One label per sample, shown above it.
    title : str

    Returns
    -------
    dict
        A plotly figure: one mesh trace per sample and one for the mean, in one scene.
    """
    if len(samples) == 0:
        raise ReportError("means view: no samples")
    meshes = [_mesh_arrays(s, f"means view sample {k}") for k, s in enumerate(samples)]
    meshes.append(_mesh_arrays(mean, "means view mean"))
    labels = [str(x) for x in titles] if titles is not None else \
        [f"sample {k + 1}" for k in range(len(samples))]
    if len(labels) != len(samples):
        raise ReportError(f"means view: {len(samples)} samples but {len(labels)} titles")
    labels.append("mean")
    width = max(float(np.ptp(v[:, 0])) for v, _ in meshes)
    top = max(float(v[:, 1].max()) for v, _ in meshes)
    gap = 1.15 * width
    shift = -0.5 * gap * (len(meshes) - 1)
    data, notes = [], []
    for k, ((v, t), label) in enumerate(zip(meshes, labels)):
        dx = shift + k * gap - float(v[:, 0].mean())
        last = k == len(meshes) - 1
        data.append(mesh_trace((v, t), colour=MEAN_COLOUR if last else SKIN, name=label,
                               offset=(dx, 0.0, 0.0)))
        notes.append({"x": float(v[:, 0].mean() + dx), "y": top + 0.08 * width,
                      "z": float(np.median(v[:, 2])), "text": html.escape(label),
                      "showarrow": False, "font": {"size": 12 if last else 10}})
    layout = _layout(title, height=420, annotations=notes)
    return {"data": data, "layout": layout}


def view_html(figure: dict[str, Any], div_id: str) -> str:
    """A ``<div>`` and the ``<script>`` that draws `figure` in it (plotly.js must be loaded
    first: `plotly_js`).

    Parameters
    ----------
    figure : dict
        ``data``, ``layout`` and optional ``frames``, as the functions above return.
    div_id : str
        The element id (letters, digits, ``-`` and ``_``).
    """
    import re

    if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_-]*", div_id):
        raise ReportError(f"view: bad element id {div_id!r}")
    spec = json.dumps({"data": figure["data"], "layout": figure["layout"],
                       "frames": figure.get("frames", [])}, separators=(",", ":"),
                      allow_nan=False)
    spec = script_json(spec)
    config = json.dumps({"responsive": True, "displaylogo": False,
                         "modeBarButtonsToRemove": ["toImage"]})
    return (f'<div id="{div_id}" class="view3d"></div>\n<script>(function () {{\n'
            f"  var spec = {spec};\n"
            f"  Plotly.newPlot({json.dumps(div_id)}, spec.data, spec.layout, {config})\n"
            f"    .then(function (gd) {{ return spec.frames.length ? "
            f"Plotly.addFrames(gd, spec.frames) : gd; }})\n"
            f"    .then(function () {{ document.getElementById({json.dumps(div_id)})"
            f".setAttribute('data-drawn', '1'); }});\n}})();</script>")


def script_json(text: str) -> str:
    """JSON text made safe inside a ``<script>`` element: every ``<``, ``>`` and ``&`` as a
    ``\\u`` escape (the same value to a JSON or JavaScript parser), so that no string in the
    data can close the element (``</script>``) or open a comment (``<!--``) that would."""
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def plotly_js() -> str:
    """plotly.js (minified, from the installed `plotly` package) in a ``<script>`` element."""
    try:
        from plotly.offline import get_plotlyjs
    except ImportError as exc:  # pragma: no cover - plotly is a dependency
        raise ReportError(f"interactive views need the plotly package: {exc}") from None
    js = get_plotlyjs().replace("</script", "<\\/script")
    return f"<script>{js}</script>"
