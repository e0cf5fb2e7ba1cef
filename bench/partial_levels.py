"""Partial levels against all-or-nothing levels on scans with a cheek hidden or the chin cut.

Each subject's neutral face (ICT-FaceKit through `facegeo.data.morphable`, or the synthetic
faces of `facegeo.data.synthetic` with ``--data synth``; no scanner effects) is pre-processed
and put in its canonical frame: its curves up to ``L`` are the gallery. The probes are the
same subjects' scans of ``--probe`` (an expression; ``neutral``: the gallery's own scans),
uncut (the reference row) and cut. A cut scan removes, in the canonical frame, the triangles of a wedge of the cheek beyond a radius (the
side a yaw of the head hides from a single viewpoint: ``--cut wedge``), or below a height (the
scan's edge under the chin: ``--cut chin``), or both; the surface distance is computed again
on what is left, and its curves are extracted twice: all-or-nothing (``before``: a level that
reaches the boundary and every level beyond it are missing) and with partial levels
(``after``: `facegeo.curves.levels.extract_curves` ``partial=True``, with each bridge of
``--bridges``: the default mirrored arc, and for comparison the cylindrical curve or the
straight chord everywhere).

Reported, per cut: levels kept (valid, of ``K``) by the cut scans, min / median / max; the
partial levels and the share of their samples bridged; how far the valid samples of the cut
probes' partial levels lie from the uncut probe's samples of the same index (mm: sample
correspondence); and, with the paper's distance, the genuine distance (a probe against the
gallery scan of its own subject) against the impostor distances (against the other
subjects' gallery scans): their medians, the share of impostor pairs closer than the
subject's genuine pair, and rank-1 identification of the probes in the gallery.

Usage::

    python bench/partial_levels.py                      # 8 ICT subjects, neutral probes
    python bench/partial_levels.py --probe smile --subjects 12 --markdown   # docs/benchmarks.md
    python bench/partial_levels.py --data synth --subjects 6
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from _markdown import provenance, table

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_MODEL = ROOT.parent / "shared" / "data" / "ict-facekit" / "ict_face_region.npz"


def cut_mesh(mesh, cut: str, wedge=(-75.0, 0.0), wedge_radius=30.0, chin_y=-50.0):
    """The canonical `mesh` without the triangles of the cut, unused vertices dropped.

    ``wedge``: centroids whose angle round the tip's axis (degrees, from ``+x``, ``+y`` up)
    lies in `wedge` and whose distance from that axis exceeds `wedge_radius` mm (one cheek,
    down to the jaw). ``chin``: centroids below ``y = chin_y`` mm. ``both``: either.
    """
    from facegeo.mesh.base import Mesh

    c = mesh.vertices[mesh.triangles].mean(axis=1)
    angle = np.degrees(np.arctan2(c[:, 1], c[:, 0]))
    drop = np.zeros(len(c), dtype=bool)
    if cut in ("wedge", "both"):
        drop |= (angle > wedge[0]) & (angle < wedge[1]) & (np.hypot(c[:, 0], c[:, 1])
                                                          > wedge_radius)
    if cut in ("chin", "both"):
        drop |= c[:, 1] < chin_y
    tri = mesh.triangles[~drop]
    used, inverse = np.unique(tri, return_inverse=True)
    return Mesh(mesh.vertices[used], inverse.reshape(tri.shape).astype(np.int32),
                name=f"{mesh.name}-{cut}")


def canonical_scans(data: str, subjects: int, seed: int, model_path: Path,
                    expression: str = "neutral"):
    from facegeo.curves.pipeline import canonicalise
    from facegeo.data.scanner import ScannerSettings
    from facegeo.mesh.preprocess import preprocess

    out = []
    if data == "ict":
        from facegeo.data.morphable import load_model, morph_scan

        model = load_model(model_path)
    for s in range(1, subjects + 1):
        if data == "ict":
            scan, _ = morph_scan(model, seed, s, expression, scanner=ScannerSettings.none(),
                                 name=f"S{s}-{expression}")
        else:
            from facegeo.data.synthetic import synth_scan

            scan, _ = synth_scan(seed, s, expression, n_vertices=8000,
                                 scanner=ScannerSettings.none(), name=f"S{s}-{expression}")
        mesh, _ = preprocess(scan.mesh)
        out.append(canonicalise(mesh))
    return out


def faces_of(canonical, cut: str | None, max_level: float, n_levels: int, n_samples: int,
             bridges=("mirror",)):
    """{"before": all-or-nothing face, <bridge>: partial-level face} of one canonical scan,
    uncut or cut."""
    from facegeo.curves.levels import extract_curves
    from facegeo.mesh.surface_distance import SurfaceDistance

    mesh, dist = canonical.mesh, canonical.distance
    if cut is not None:
        mesh = cut_mesh(canonical.mesh, cut)
        dist = SurfaceDistance(mesh, method="heat").from_point(np.zeros(3))
    out = {}
    for label in ("before", *bridges):
        face = extract_curves(mesh, dist, max_level, n_levels=n_levels, n_samples=n_samples,
                              min_levels=1, partial=label != "before",
                              bridge=label if label != "before" else "mirror")
        face.attrs["scan_id"] = f"{mesh.name}-{label}"
        out[label] = face
    return out


def separation(gallery, probes) -> dict:
    """Genuine (probe i, gallery i) against impostor (probe i, gallery j != i) paper
    distances."""
    from facegeo.geometry.face_space import pairwise_distances

    n = len(gallery)
    faces = list(gallery) + list(probes)
    block = pairwise_distances(faces, rows=np.arange(n, 2 * n), cols=np.arange(n)).total
    genuine = np.diag(block)
    impostor = block[~np.eye(n, dtype=bool)].reshape(n, n - 1)
    closer = (impostor < genuine[:, None]).mean()
    rank1 = float((np.argmin(block, axis=1) == np.arange(n)).mean())
    return {"genuine": float(np.median(genuine)), "impostor": float(np.median(impostor)),
            "closer": float(closer), "rank1": rank1}


def correspondence(uncut, after) -> float:
    """Median distance (mm) between the valid samples of the cut scans' partial levels and
    the uncut scan's samples of the same index; NaN without partial levels."""
    gaps = []
    for u, a in zip(uncut, after):
        for k in np.flatnonzero(a.partial_levels & u.valid):
            ok = a.sample_valid[k]
            gaps.append(np.linalg.norm(a.points[k][ok] - u.points[k][ok], axis=1))
    return float(np.median(np.concatenate(gaps))) if gaps else float("nan")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", choices=("ict", "synth"), default="ict")
    parser.add_argument("--model", type=Path, default=DEFAULT_MODEL)
    parser.add_argument("--subjects", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-level", type=float, default=80.0)
    parser.add_argument("--levels", type=int, default=20)
    parser.add_argument("--points", type=int, default=100)
    parser.add_argument("--cuts", default="wedge,chin,both")
    parser.add_argument("--probe", default="neutral", help="the probes' expression")
    parser.add_argument("--bridges", default="mirror,cylinder,chord",
                        help="bridges of the partial levels to compare (the first: the default)")
    parser.add_argument("--markdown", action="store_true")
    args = parser.parse_args(argv)

    t0 = time.process_time()
    gallery_scans = canonical_scans(args.data, args.subjects, args.seed, args.model)
    probe_scans = (gallery_scans if args.probe == "neutral" else
                   canonical_scans(args.data, args.subjects, args.seed, args.model, args.probe))
    crit = [s.critical.level for s in gallery_scans + probe_scans]
    gallery = [faces_of(s, None, args.max_level, args.levels, args.points)["before"]
               for s in gallery_scans]
    uncut = [faces_of(s, None, args.max_level, args.levels, args.points)["before"]
             for s in probe_scans]
    rows = []

    def row(cut, label, faces):
        kept = np.array([f.n_valid for f in faces])
        partial = np.array([int(f.partial_levels.sum()) for f in faces])
        bridged = [(~f.sample_valid[f.partial_levels]).mean() for f in faces
                   if f.partial_levels.any()]
        sep = separation(gallery, faces)
        rows.append([
            cut, label, f"{kept.min()} / {int(np.median(kept))} / {kept.max()}",
            f"{int(np.median(partial))}", f"{100 * np.mean(bridged):.0f}%" if bridged else "-",
            f"{correspondence(uncut, faces):.2f}" if bridged else "-",
            f"{sep['genuine']:.2f}", f"{sep['impostor']:.2f}", f"{100 * sep['closer']:.1f}%",
            f"{100 * sep['rank1']:.0f}%"])

    row("none", "-", uncut)
    bridges = tuple(args.bridges.split(","))
    for cut in args.cuts.split(","):
        faces = [faces_of(s, cut, args.max_level, args.levels, args.points, bridges)
                 for s in probe_scans]
        row(cut, "before", [f["before"] for f in faces])
        for bridge in bridges:
            row(cut, f"after ({bridge})", [f[bridge] for f in faces])
    cpu = time.process_time() - t0
    header = ["cut", "levels", f"kept of {args.levels} (min / median / max)",
              "partial (median)", "bridged samples", "sample offset (mm)",
              "genuine d (median)", "impostor d (median)", "impostors closer",
              "rank-1"]
    title = (f"{args.subjects} {'ICT-FaceKit' if args.data == 'ict' else 'synthetic'} "
             f"subjects, gallery neutral, probes {args.probe}; L = {args.max_level:g} mm, "
             f"K = {args.levels}, N = {args.points}; critical levels of the uncut scans "
             f"{min(crit):.0f} to {max(crit):.0f} mm; CPU {cpu:.0f} s")
    if args.markdown:
        print(provenance(argv))
        print()
    print(title)
    print()
    print(table(header, rows, "ll" + "r" * (len(header) - 2)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
