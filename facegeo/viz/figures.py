"""Figures of the workflow (matplotlib, Agg backend), each saved as PNG and PDF.

Every function takes arrays (no stores, no files to read), draws one figure and writes
``<out>.png`` and ``<out>.pdf`` (`out` given with or without a suffix), atomically. It returns
the written paths.

Meshes are drawn without OpenGL: triangles are projected orthographically along the view
direction (after an optional rotation `view`), sorted back to front and filled with a
Gouraud-interpolated Lambert shade (or a colour map of per-vertex values), so figures render
on headless machines and are deterministic. Faces rebuilt from level curves are drawn through
`curve_surface`, a spline surface with several times the curves' rings and samples. The default view looks at the canonical frame of docs/method.md from the
front (+z towards the viewer, +y up).

Figures of the paper they reproduce: `distance_matrix_figure` (Fig. 13), `surfaces_figure`
(geodesic paths with the energy curve, Figs. 8 to 11), `deformation_figure` (Fig. 12),
`means_figure` (Figs. 14, 15), `curves_figure` (Fig. 4), `preprocess_figure` (Fig. 2);
`cmc_figure` and `roc_figure` compare recognition methods; `sweep_figure` plots a rate
against each swept parameter.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.artist import Artist  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402

from facegeo.core.atomic import atomic_output
from facegeo.core.errors import ReportError  # noqa: E402
from facegeo.viz.surfaces import curve_surface, face_surface  # noqa: E402, F401  (re-exported)

if TYPE_CHECKING:  # pandas is imported by the figures that take tables, when drawn
    import pandas as pd

MeshArrays = tuple[np.ndarray, np.ndarray]  # (vertices (n, 3) mm, triangles (m, 3) int)

#: Metadata that makes matplotlib's PNG and PDF output byte-reproducible.
_PNG_META = {"Software": None}
_PDF_META = {"Creator": None, "Producer": None, "CreationDate": None}


# --------------------------------------------------------------------------- saving


def _stem(out: str | os.PathLike) -> Path:
    out = Path(out)
    return out.with_suffix("") if out.suffix.lower() in (".png", ".pdf") else out


def save(fig: plt.Figure, out: str | os.PathLike, dpi: int = 150) -> list[Path]:
    """Write `fig` as ``<out>.png`` and ``<out>.pdf`` (atomically) and close it.

    Parameters
    ----------
    fig : Figure
    out : path-like
        Path stem; a ``.png`` or ``.pdf`` suffix is replaced.
    dpi : int
        Resolution of the PNG.

    Returns
    -------
    list of Path
        The PNG and the PDF.
    """
    stem = _stem(out)
    written = []
    try:
        for ext, meta in ((".png", _PNG_META), (".pdf", _PDF_META)):
            dest = stem.with_name(stem.name + ext)
            with atomic_output(dest) as tmp:
                fig.savefig(tmp, dpi=dpi, metadata=meta, format=ext[1:])
            written.append(dest)
    finally:
        plt.close(fig)
    return written


# --------------------------------------------------------------------------- mesh drawing


def _as_mesh(mesh, name: str) -> MeshArrays:
    if hasattr(mesh, "vertices") and hasattr(mesh, "triangles"):
        v, t = mesh.vertices, mesh.triangles
    else:
        try:
            v, t = mesh
        except (TypeError, ValueError):
            raise ReportError(f"{name}: expected (vertices, triangles) or a Mesh") from None
    v = np.asarray(v, dtype=np.float64)
    t = np.asarray(t, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or t.ndim != 2 or t.shape[1] != 3:
        raise ReportError(f"{name}: vertices must be (n, 3) and triangles (m, 3), "
                          f"got {v.shape} and {t.shape}")
    if len(t) == 0:
        raise ReportError(f"{name}: mesh has no triangles")
    if t.min() < 0 or t.max() >= len(v):
        raise ReportError(f"{name}: triangle index out of range")
    return v, t


def _view_matrix(view) -> np.ndarray:
    """(4, 4) transform applied before projecting along z."""
    if view is None:
        return np.eye(4)
    m = np.asarray(view, dtype=np.float64)
    if m.shape == (3, 3):
        out = np.eye(4)
        out[:3, :3] = m
        return out
    if m.shape == (4, 4):
        return m
    raise ReportError(f"view: expected a (3, 3) rotation or (4, 4) transform, got {m.shape}")


class GouraudMesh(Artist):
    """Triangles with per-vertex colours, interpolated across each triangle (Gouraud shading),
    drawn in the given order (back to front) through the renderer's
    ``draw_gouraud_triangles`` (Agg and PDF both implement it).

    Parameters
    ----------
    triangles : (m, 3, 2) float
        Triangle corners in data coordinates.
    colours : (m, 3, 4) float
        RGBA at each corner.
    """

    def __init__(self, triangles: np.ndarray, colours: np.ndarray):
        super().__init__()
        self.triangles = np.ascontiguousarray(triangles, dtype=np.float64)
        self.colours = np.ascontiguousarray(colours, dtype=np.float64)

    def draw(self, renderer):
        if not self.get_visible() or len(self.triangles) == 0:
            return
        renderer.open_group("gouraud_mesh", gid=self.get_gid())
        gc = renderer.new_gc()
        gc.set_antialiased(False)
        renderer.draw_gouraud_triangles(gc, self.triangles, self.colours,
                                        self.axes.transData.frozen())
        gc.restore()
        renderer.close_group("gouraud_mesh")
        self.stale = False


def draw_mesh(ax, mesh, values: np.ndarray | None = None, view=None, cmap: str = "viridis",
              vmin: float | None = None, vmax: float | None = None, colour=(0.82, 0.74, 0.66),
              light=(0.3, 0.4, 1.0), name: str = "mesh", shading: str = "gouraud"):
    """Draw a mesh on 2-D axes by orthographic projection along z after `view`.

    With ``shading="gouraud"`` (the default) each vertex gets a Lambert shade from its
    area-weighted normal (two-sided: ``0.25 + 0.75 |n . light|``), and colours are
    interpolated across triangles; ``"flat"`` shades each triangle by its own normal.
    Triangles are painted back to front (mean depth).

    Parameters
    ----------
    ax : Axes
    mesh : Mesh or (vertices (n, 3), triangles (m, 3))
    values : (n,) float, optional
        Per-vertex values shown with `cmap` (shaded); otherwise a uniform `colour`.
    view : (3, 3) or (4, 4) float, optional
        Applied to the vertices first (e.g. a scan's frame, scan -> canonical).
    cmap, vmin, vmax : colour map and its limits for `values`.
    colour : RGB in [0, 1]
    light : (3,) float
        Light direction in view coordinates.
    name : str
        Used in error messages.
    shading : {"gouraud", "flat"}

    Returns
    -------
    GouraudMesh, PolyCollection or ScalarMappable
        The drawn artist, or with `values` a mappable for a colour bar.
    """
    from facegeo.mesh.topology import triangle_normals, vertex_normals  # scipy: when drawn

    if shading not in ("gouraud", "flat"):
        raise ReportError(f"{name}: shading must be 'gouraud' or 'flat', got {shading!r}")
    v, t = _as_mesh(mesh, name)
    m = _view_matrix(view)
    p = v @ m[:3, :3].T + m[:3, 3]
    tri = p[t]  # (m, 3, 3)
    normal = triangle_normals(p, t)
    norm = np.linalg.norm(normal, axis=1)
    keep = norm > 0
    tri, normal, t_kept = tri[keep], normal[keep] / norm[keep, None], t[keep]
    light = np.asarray(light, dtype=np.float64)
    light = light / np.linalg.norm(light)
    order = np.argsort(tri[:, :, 2].mean(axis=1), kind="stable")  # far (small z) first
    if values is not None:
        values = np.asarray(values, dtype=np.float64)
        if values.shape != (len(v),):
            raise ReportError(f"{name}: values must have shape ({len(v)},), got {values.shape}")
        lo = np.nanmin(values) if vmin is None else vmin
        hi = np.nanmax(values) if vmax is None else vmax
    if shading == "gouraud":
        vn = vertex_normals(p, t_kept)
        vshade = 0.25 + 0.75 * np.abs(vn @ light)
        if values is not None:
            normed = (values - lo) / (hi - lo) if hi > lo else np.zeros_like(values)
            vrgba = np.asarray(plt.get_cmap(cmap)(np.clip(normed, 0, 1)), dtype=np.float64)
        else:
            vrgba = np.tile(np.array([*colour, 1.0]), (len(v), 1))
        vrgba = vrgba.copy()
        vrgba[:, :3] *= vshade[:, None]
        artist = GouraudMesh(tri[order][:, :, :2], vrgba[t_kept[order]])
        ax.add_artist(artist)
    else:
        shade = 0.25 + 0.75 * np.abs(normal @ light)
        if values is not None:
            face_values = values[t_kept].mean(axis=1)
            normed = (face_values - lo) / (hi - lo) if hi > lo else np.zeros_like(face_values)
            rgba = plt.get_cmap(cmap)(np.clip(normed, 0, 1))
        else:
            rgba = np.tile(np.array([*colour, 1.0]), (len(tri), 1))
        rgba = rgba.copy()
        rgba[:, :3] *= shade[:, None]
        artist = PolyCollection(tri[order][:, :, :2], facecolors=rgba[order], edgecolors="none",
                                antialiased=False)
        ax.add_collection(artist)
    lo_xy, hi_xy = p[:, :2].min(axis=0), p[:, :2].max(axis=0)
    pad = 0.03 * float((hi_xy - lo_xy).max() or 1.0)
    ax.set_xlim(lo_xy[0] - pad, hi_xy[0] + pad)
    ax.set_ylim(lo_xy[1] - pad, hi_xy[1] + pad)
    ax.set_aspect("equal")
    ax.set_axis_off()
    if values is not None:
        mappable = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(lo, hi))
        mappable.set_array([])
        return mappable
    return artist


def energy_changed(energy: Sequence[float] | None) -> bool:
    """Whether path straightening lowered the energy by more than
    `facegeo.core.tolerances.ENERGY_PLOT_MIN_REL_CHANGE` of its initial value (so that an energy
    plot shows something)."""
    from facegeo.core.tolerances import ENERGY_PLOT_MIN_REL_CHANGE

    if energy is None:
        return False
    e = np.asarray(energy, dtype=np.float64)
    e = e[np.isfinite(e)]
    if len(e) < 2:
        return False
    scale = max(abs(float(e[0])), np.finfo(float).tiny)
    return float(e.max() - e.min()) > ENERGY_PLOT_MIN_REL_CHANGE * scale


# --------------------------------------------------------------------------- recognition


def distance_matrix_figure(distances: np.ndarray, scans: pd.DataFrame, out: str | os.PathLike,
                           title: str = "Distance matrix", cmap: str = "gray",
                           expression_order: Sequence[str] | None = None) -> list[Path]:
    """The distance matrix as an image, scans grouped by subject (paper Fig. 13).

    Parameters
    ----------
    distances : (n, n) float
    scans : DataFrame
        ``n`` rows, columns ``scan_id``, ``subject``, ``expression`` (the matrix order).
    out : path-like
    title : str
    cmap : str
        Dark is near (the paper's convention with ``gray``).
    expression_order : sequence of str, optional
        Order of expressions inside each subject's block (default: first appearance).
    """
    d = np.asarray(distances, dtype=np.float64)
    if d.ndim != 2 or d.shape[0] != d.shape[1] or d.shape[0] != len(scans):
        raise ReportError(f"distance matrix: shape {d.shape} does not match {len(scans)} scans")
    scans = scans.reset_index(drop=True)
    exprs = list(expression_order) if expression_order is not None else \
        list(dict.fromkeys(scans["expression"].astype(str)))
    rank = {e: i for i, e in enumerate(exprs)}
    import pandas as pd

    key = pd.DataFrame({"subject": scans["subject"].astype(str),
                        "expr": scans["expression"].astype(str).map(lambda e: rank.get(e, len(rank))),
                        "scan_id": scans["scan_id"].astype(str)})
    order = key.sort_values(["subject", "expr", "scan_id"], kind="stable").index.to_numpy()
    d = d[np.ix_(order, order)]
    subj = key["subject"].to_numpy()[order]
    n = len(d)
    size = min(12.0, 3.0 + 0.12 * n)
    fig, ax = plt.subplots(figsize=(size + 1.5, size))
    im = ax.imshow(d, cmap=cmap, interpolation="nearest")
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label="distance")
    bounds = np.flatnonzero(subj[1:] != subj[:-1]) + 1
    for b in bounds:
        ax.axhline(b - 0.5, color="tab:red", lw=0.8)
        ax.axvline(b - 0.5, color="tab:red", lw=0.8)
    starts = np.concatenate([[0], bounds])
    ends = np.concatenate([bounds, [n]])
    centres = (starts + ends - 1) / 2
    names = subj[starts]
    step = max(1, len(names) // 30)
    ax.set_xticks(centres[::step], names[::step], rotation=90, fontsize=7)
    ax.set_yticks(centres[::step], names[::step], fontsize=7)
    ax.set_title(title)
    ax.set_xlabel("subject")
    ax.set_ylabel("subject")
    fig.tight_layout()
    return save(fig, out)


def cmc_figure(cmcs: Mapping[str, pd.DataFrame], out: str | os.PathLike,
               title: str = "Identification (CMC)") -> list[Path]:
    """CMC curves of several methods on one axes.

    Parameters
    ----------
    cmcs : mapping of method name to DataFrame with columns ``rank``, ``rate``
    out : path-like
    """
    if not cmcs:
        raise ReportError("cmc figure: no curves given")
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    for name, cmc in cmcs.items():
        ax.step(cmc["rank"], cmc["rate"], where="post", marker="o", ms=3,
                label=f"{name} (rank-1 {float(cmc['rate'].iloc[0]):.3f})")
    ax.set_xlabel("rank")
    ax.set_ylabel("identification rate")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    ax.set_title(title)
    fig.tight_layout()
    return save(fig, out)


def roc_figure(rocs: Mapping[str, pd.DataFrame], out: str | os.PathLike,
               eers: Mapping[str, float] | None = None,
               title: str = "Verification (ROC)") -> list[Path]:
    """ROC curves (verification rate against false-accept rate, log FAR axis).

    Parameters
    ----------
    rocs : mapping of method name to DataFrame with columns ``far``, ``vr``
    out : path-like
    eers : mapping of method name to EER, optional (shown in the legend)
    """
    if not rocs:
        raise ReportError("roc figure: no curves given")
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    floor = 1.0
    for name, roc in rocs.items():
        far = roc["far"].to_numpy()
        vr = roc["vr"].to_numpy()
        positive = far[far > 0]
        if len(positive):
            floor = min(floor, positive.min())
        label = name if not eers or name not in eers else f"{name} (EER {eers[name]:.3f})"
        ax.plot(np.maximum(far, 1e-12), vr, label=label, drawstyle="default")
    ax.set_xscale("log")
    ax.set_xlim(max(min(floor, 1e-3) / 2, 1e-6), 1.0)
    ax.axvline(1e-3, color="0.6", lw=0.8, ls="--")
    ax.set_xlabel("false accept rate")
    ax.set_ylabel("verification rate")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="lower right")
    ax.set_title(title)
    fig.tight_layout()
    return save(fig, out)


def sweep_figure(table: pd.DataFrame, parameters: Sequence[str], out: str | os.PathLike,
                 metrics: Sequence[str] = ("rank1",), method_column: str = "method",
                 title: str = "Sweep") -> list[Path]:
    """Recognition rate against each swept parameter (one panel per parameter).

    Parameters
    ----------
    table : DataFrame
        One row per (combination, method): the parameter columns, `method_column` and the
        `metrics` columns. Other parameters are averaged over within a panel.
    parameters : sequence of str
        Columns of `table` that were swept.
    out : path-like
    metrics : sequence of str
        Columns drawn (e.g. ``rank1``, ``eer``).
    """
    missing = [c for c in [*parameters, *metrics] if c not in table.columns]
    if missing:
        raise ReportError(f"sweep table: missing columns {missing}")
    if not parameters:
        raise ReportError("sweep figure: no parameters")
    fig, axes = plt.subplots(1, len(parameters), figsize=(4.2 * len(parameters), 3.6),
                             squeeze=False)
    methods = table[method_column].unique() if method_column in table else [None]
    for ax, param in zip(axes[0], parameters):
        for method in methods:
            sub = table if method is None else table[table[method_column] == method]
            for metric in metrics:
                g = sub.groupby(param, sort=True)[metric].mean()
                x = g.index.to_numpy()
                numeric = np.issubdtype(np.asarray(x).dtype, np.number)
                xs = x if numeric else np.arange(len(x))
                label = metric if method is None else f"{method} {metric}"
                ax.plot(xs, g.to_numpy(), marker="o", label=label)
                if not numeric:
                    ax.set_xticks(xs, [str(v) for v in x])
        ax.set_xlabel(param)
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("rate")
    axes[0][-1].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return save(fig, out)


# --------------------------------------------------------------------------- surfaces


def surfaces_figure(surfaces: Sequence, out: str | os.PathLike,
                    energy: Sequence[float] | None = None, titles: Sequence[str] | None = None,
                    view=None, title: str | None = None) -> list[Path]:
    """Surfaces side by side (a geodesic path, paper Figs. 8 to 11), with the energy curve.

    Parameters
    ----------
    surfaces : sequence of Mesh or (vertices (n, 3), triangles (m, 3))
        The surfaces along the path, in order (e.g. five equally spaced times).
    out : path-like
    energy : (iterations,) float, optional
        Path energy per straightening iteration, drawn in a last panel when straightening
        changed it (`energy_changed`); otherwise that panel says "converged at the initial
        path".
    titles : sequence of str, optional
        One per surface (e.g. ``t = 0.25``).
    view : (3, 3) or (4, 4), optional
        Applied to every surface before drawing.
    title : str, optional
    """
    if len(surfaces) == 0:
        raise ReportError("surfaces figure: no surfaces")
    n = len(surfaces) + (energy is not None)
    fig, axes = plt.subplots(1, n, figsize=(2.6 * n, 3.2), squeeze=False)
    for k, surf in enumerate(surfaces):
        draw_mesh(axes[0][k], surf, view=view, name=f"surface {k}")
        if titles is not None:
            axes[0][k].set_title(titles[k], fontsize=9)
    if energy is not None:
        e = np.asarray(energy, dtype=np.float64)
        ax = axes[0][-1]
        if energy_changed(e):
            ax.plot(np.arange(len(e)), e, marker=".")
            ax.set_xlabel("iteration")
            ax.set_ylabel("path energy")
            ax.grid(alpha=0.3)
        else:
            ax.set_axis_off()
            ax.text(0.5, 0.5, f"converged at the\ninitial path\n(energy {e[-1]:.4g})",
                    ha="center", va="center", fontsize=9, transform=ax.transAxes)
        ax.set_box_aspect(1)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save(fig, out)


def deformation_figure(mesh, magnitude: np.ndarray, out: str | os.PathLike, view=None,
                       title: str = "Deformation magnitude", cmap: str = "jet",
                       label: str = "|dΨ/dt(0)|") -> list[Path]:
    """Per-point deformation magnitude as a colour map on the source face (paper Fig. 12).

    Parameters
    ----------
    mesh : Mesh or (vertices (n, 3), triangles (m, 3))
    magnitude : (n,) float
        Value at each vertex (e.g. ``|dΨ/dt(0)|``).
    out : path-like
    """
    fig, ax = plt.subplots(figsize=(4.8, 4.4))
    mappable = draw_mesh(ax, mesh, values=magnitude, view=view, cmap=cmap, name="deformation")
    fig.colorbar(mappable, ax=ax, fraction=0.046, pad=0.04, label=label)
    ax.set_title(title)
    fig.tight_layout()
    return save(fig, out)


def note_figure(text: str, out: str | os.PathLike, title: str | None = None) -> list[Path]:
    """A figure that says, in place of the one named by `out`, why that figure could not be
    drawn (e.g. a data set with no pair of scans of one person).

    Parameters
    ----------
    text : str
        The reason, wrapped to the figure's width.
    out : path-like
        Path stem (PNG and PDF are written, as by `save`).
    title : str, optional
    """
    import textwrap

    fig = plt.figure(figsize=(6.0, 2.4))
    if title:
        fig.suptitle(title)
    fig.text(0.5, 0.45, "\n".join(textwrap.wrap(text, 60)), ha="center", va="center",
             fontsize=10, color="0.3")
    return save(fig, out)


def means_figure(samples: Sequence, mean, out: str | os.PathLike,
                 titles: Sequence[str] | None = None, view=None,
                 title: str = "Karcher mean") -> list[Path]:
    """The samples and their Karcher mean beside them (paper Figs. 14, 15).

    Parameters
    ----------
    samples : sequence of Mesh or (vertices, triangles)
    mean : Mesh or (vertices, triangles)
    out : path-like
    titles : sequence of str, optional
        One per sample.
    """
    if len(samples) == 0:
        raise ReportError("means figure: no samples")
    n = len(samples) + 1
    fig, axes = plt.subplots(1, n, figsize=(2.4 * n, 3.0), squeeze=False)
    for k, s in enumerate(samples):
        draw_mesh(axes[0][k], s, view=view, name=f"sample {k}")
        if titles is not None:
            axes[0][k].set_title(titles[k], fontsize=8)
    draw_mesh(axes[0][-1], mean, view=view, colour=(0.62, 0.72, 0.86), name="mean")
    axes[0][-1].set_title("mean", fontsize=9, fontweight="bold")
    fig.suptitle(title)
    fig.tight_layout()
    return save(fig, out)


def curves_figure(mesh, points: np.ndarray, out: str | os.PathLike, view=None,
                  title: str = "Level curves", cmap: str = "plasma") -> list[Path]:
    """Level curves drawn on the surface (paper Fig. 4).

    Parameters
    ----------
    mesh : Mesh or (vertices (n, 3), triangles (m, 3))
        The surface, in the same frame as `points` (after `view`).
    points : (K, N, 3) float, mm
        Closed curves; drawn closed, coloured by level, with the start points marked.
    out : path-like
    view : (3, 3) or (4, 4), optional
        Applied to the mesh and the curves.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 3 or pts.shape[2] != 3:
        raise ReportError(f"curves: points must have shape (K, N, 3), got {pts.shape}")
    m = _view_matrix(view)
    q = pts @ m[:3, :3].T + m[:3, 3]
    fig, ax = plt.subplots(figsize=(4.8, 5.2))
    draw_mesh(ax, mesh, view=view, name="curves surface")
    colours = plt.get_cmap(cmap)(np.linspace(0.05, 0.95, len(q)))
    for k in range(len(q)):
        c = np.concatenate([q[k], q[k][:1]])
        ax.plot(c[:, 0], c[:, 1], color=colours[k], lw=1.0)
    ax.plot(q[:, 0, 0], q[:, 0, 1], "o", color="k", ms=2.5, label="start points")
    ax.legend(loc="lower right", fontsize=7)
    ax.set_title(title)
    fig.tight_layout()
    return save(fig, out)


def preprocess_figure(before, after, out: str | os.PathLike, view=None,
                      titles: Sequence[str] = ("raw scan", "pre-processed"),
                      title: str | None = None) -> list[Path]:
    """A scan before and after pre-processing (paper Fig. 2).

    Parameters
    ----------
    before, after : Mesh or (vertices, triangles)
    out : path-like
    view : (3, 3) or (4, 4), optional
        Applied to both (e.g. the scan's frame, so that both are seen from the front).
    """
    fig, axes = plt.subplots(1, 2, figsize=(7.0, 4.0))
    for ax, mesh, t, name in zip(axes, (before, after), titles, ("before", "after")):
        draw_mesh(ax, mesh, view=view, name=name)
        v, tri = _as_mesh(mesh, name)
        ax.set_title(f"{t}\n{len(v)} vertices, {len(tri)} triangles", fontsize=9)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save(fig, out)


# --------------------------------------------------------------------------- fitted metric


def metric_weights_figure(points: np.ndarray, coefficients: np.ndarray, arc: np.ndarray | None,
                          out: str | os.PathLike, levels: np.ndarray | None = None,
                          title: str = "Fitted metric weights") -> list[Path]:
    """The fitted metric painted on the curves of a (mean) face, viewed from the front.

    Left: every level curve coloured sample by sample by the velocity weight of the metric
    there, ``B_k w_k(s)`` (``B_k``: the level's coefficient of ``d_C^2`` in ``d_H^2``;
    ``w_k``: the per-sample weights of C's metric), on a logarithmic scale, with each start
    point (s = 0, forehead side) marked by a dot whose size grows with the start-point weight
    of its level. Right: the three parts' coefficients per level (their share of the total).

    Parameters
    ----------
    points : (K, N, 3) float, mm
        Curves in the canonical frame (x right, y up, z out of the face).
    coefficients : (3, K) float
        ``FaceMetric.coefficients()``: start, velocity, length factor of each level.
    arc : (K, N) float or None
        ``w_k(s_i)`` (None: 1).
    out : path-like
    levels : (K,) float, mm, optional
        Level values for the right panel's axis (default 1..K).
    """
    from matplotlib.collections import LineCollection
    from matplotlib.colors import LogNorm

    pts = np.asarray(points, dtype=np.float64)
    coef = np.asarray(coefficients, dtype=np.float64)
    if pts.ndim != 3 or pts.shape[2] != 3:
        raise ReportError(f"metric weights: points must have shape (K, N, 3), got {pts.shape}")
    k_levels, n = pts.shape[:2]
    if coef.shape != (3, k_levels):
        raise ReportError(f"metric weights: coefficients must have shape (3, {k_levels}), "
                          f"got {coef.shape}")
    w = np.ones((k_levels, n)) if arc is None else np.asarray(arc, dtype=np.float64)
    if w.shape != (k_levels, n):
        raise ReportError(f"metric weights: arc weights must have shape ({k_levels}, {n})")
    vel = coef[1][:, None] * w                                       # (K, N)
    positive = vel[vel > 0]
    lo = float(positive.min()) if positive.size else 1e-3
    hi = float(vel.max()) if positive.size else 1.0
    lo = max(lo, hi * 1e-3)
    norm = LogNorm(vmin=lo, vmax=max(hi, lo * 1.0001))
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(9.5, 5.0),
                                 gridspec_kw={"width_ratios": [1.25, 1.0]})
    segs, vals = [], []
    for k in range(k_levels):
        c = np.concatenate([pts[k], pts[k][:1]])[:, :2]
        # segment i joins samples i and i + 1 and carries the weight of sample i
        segs.extend(np.stack([c[:-1], c[1:]], axis=1))
        vals.extend(np.maximum(vel[k], lo))
    lc = LineCollection(segs, cmap="viridis", norm=norm, linewidths=2.0)
    lc.set_array(np.asarray(vals))
    ax.add_collection(lc)
    zero = np.flatnonzero(coef[1] <= 0)
    for k in zero:  # levels the metric ignores in v: thin grey
        c = np.concatenate([pts[k], pts[k][:1]])
        ax.plot(c[:, 0], c[:, 1], color="0.75", lw=0.6, ls=":")
    sp = coef[0] / coef[0].max() if coef[0].max() > 0 else np.zeros(k_levels)
    ax.scatter(pts[:, 0, 0], pts[:, 0, 1], s=4 + 60 * sp, c="crimson", zorder=3,
               label="start point (size: its weight)")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x, mm")
    ax.set_ylabel("y, mm")
    ax.legend(loc="lower right", fontsize=7)
    fig.colorbar(lc, ax=ax, shrink=0.8, label="velocity weight B_k w_k(s) (log)")
    ax.set_title("velocity weight on each level and arc")
    lv = np.arange(1, k_levels + 1) if levels is None else np.asarray(levels, dtype=np.float64)
    share = coef / np.maximum(coef.sum(axis=1, keepdims=True), 1e-300)
    for i, (name, colour) in enumerate((("start", "crimson"), ("velocity", "tab:green"),
                                        ("length", "tab:blue"))):
        bx.plot(lv, share[i], "o-", color=colour, ms=3, label=name)
    bx.set_xlabel("level, mm" if levels is not None else "level")
    bx.set_ylabel("share of the part's total weight")
    bx.set_title("weight of each level, per part")
    bx.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return save(fig, out)
