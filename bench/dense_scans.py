"""Cost of dense scans: pre-processing, frame and curves against the scanner's density.

For range scans of a morphable-model face (`facegeo.data.morphable.morph_scan` with
`RangeScannerSettings` at each grid pitch of `--pitches`, frontal: yaw and pitch 0; when the
ICT-FaceKit extract is at `--model`), else of a synthetic face, and for dense synthetic
meshes (`synth_scan(3, 1, "smile", n_vertices=...)` for each of `--vertices`), prints the
points of the scan, the CPU seconds (`time.process_time`) of `preprocess` (default
options), `canonicalise(..., distance=...)` (`--distance`, by default the workflow's heat
method) and the curves at `--level` mm (the largest
level the scan allows where that is less), the vertices after pre-processing and, for the
range scans, the nose-tip error against the truth (mm); the median of `--repeat` runs of
each scan. One warm-up scan first (kernels compiled or loaded). `--options` passes PreprocessOptions keywords (JSON) to compare
settings in one run, e.g. '{"min_edge_length": null}' for the input's own density.

    python bench/dense_scans.py --markdown
    python bench/dense_scans.py --pitches 0.6 --vertices 100000 --options '{"min_edge_length": null}'
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from _markdown import provenance, table as md_table

DEFAULT_MODEL = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "ict-facekit" \
    / "ict_face_region.npz"


def _cpu(fn):
    t0 = time.process_time()
    out = fn()
    return out, time.process_time() - t0


def measure(mesh, truth, level, options, distance):
    """One scan: (points, preprocess s, frame s, curves s, level used, vertices after,
    nose-tip error mm or None)."""
    from facegeo.curves.levels import AUTO_LEVEL_SAFETY
    from facegeo.curves.pipeline import CurveOptions, canonicalise, face_from_canonical
    from facegeo.mesh.preprocess import PreprocessOptions, preprocess

    popts = PreprocessOptions(**options)
    (clean, summary), t_pre = _cpu(lambda: preprocess(mesh, popts))
    canonical, t_frame = _cpu(lambda: canonicalise(clean, distance=distance))
    lv = float(min(level, AUTO_LEVEL_SAFETY * canonical.critical.level))
    _, t_curves = _cpu(lambda: face_from_canonical(
        canonical, CurveOptions(max_level=lv, distance=distance)))
    err = (None if truth is None
           else float(np.linalg.norm(np.asarray(canonical.nose_tip) - truth)))
    return (mesh.n_vertices, t_pre, t_frame, t_curves, lv, clean.n_vertices, err)


def measure_median(mesh, truth, level, options, distance, repeat):
    """`measure` `repeat` times: the median of each CPU time (the rest is the same every
    time)."""
    runs = [measure(mesh, truth, level, options, distance) for _ in range(repeat)]
    times = np.median([r[1:4] for r in runs], axis=0)
    return (runs[0][0], *map(float, times), *runs[0][4:])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pitches", default="1.1,0.6,0.35",
                    help="range-scanner grid pitches, mm (default 1.1,0.6,0.35: about 30k, "
                         "100k and 300k points)")
    ap.add_argument("--vertices", default="30000,100000",
                    help="dense synthetic meshes, vertices (default 30000,100000)")
    ap.add_argument("--level", type=float, default=80.0, help="largest level L, mm")
    ap.add_argument("--distance", default="heat", choices=["heat", "dijkstra", "exact"],
                    help="surface-distance method of the frame and curves (default heat, the "
                         "workflow's default)")
    ap.add_argument("--repeat", type=int, default=3,
                    help="runs per scan; the table gives the median CPU times (default 3)")
    ap.add_argument("--options", default="{}", help="PreprocessOptions keywords, JSON")
    ap.add_argument("--model", type=Path, default=DEFAULT_MODEL,
                    help="morphable-model file (default: the ICT-FaceKit extract beside the "
                         "repository); synthetic range scans when it is not there")
    ap.add_argument("--markdown", action="store_true", help="print the table as markdown")
    args = ap.parse_args(argv)
    options = json.loads(args.options)

    from facegeo.core._open3d import open3d
    from facegeo.data.range_scanner import RangeScannerSettings
    from facegeo.data.synthetic import synth_scan

    open3d()
    frontal = dict(yaw=(0.0, 0.0), pitch=(0.0, 0.0))
    if args.model.is_file():
        from facegeo.data.morphable import load_model, morph_scan

        model = load_model(args.model)
        source = "morphable"

        def range_scan(p):
            return morph_scan(model, 0, 1, "neutral", scanner=RangeScannerSettings(
                grid_pitch=p, **frontal))[0]
    else:
        source = "synthetic"

        def range_scan(p):
            return synth_scan(0, 1, "neutral", scanner=RangeScannerSettings(
                grid_pitch=p, **frontal))[0]

    def truth_of(scan):
        tip = getattr(scan, "nose_tip", None)
        return None if tip is None else np.asarray(tip, dtype=float)

    warm = synth_scan(3, 1, "smile", n_vertices=20000)[0].mesh
    measure(warm, None, args.level, options, args.distance)
    rows = []
    for p in (float(x) for x in args.pitches.split(",") if x):
        scan = range_scan(p)
        rows.append((f"{source} range scan, pitch {p:g} mm",
                     *measure_median(scan.mesh, truth_of(scan), args.level, options,
                                    args.distance, args.repeat)))
    for n in (int(x) for x in args.vertices.split(",") if x):
        mesh = synth_scan(3, 1, "smile", n_vertices=n)[0].mesh
        rows.append((f"synthetic mesh, {n:,} vertices", *measure_median(
            mesh, None, args.level, options, args.distance, args.repeat)))
    header = ["scan", "points", "preprocess (s)", "frame (s)", "curves (s)", "total (s)",
              "L (mm)", "vertices after", "nose-tip error (mm)"]
    table = [[r[0], f"{r[1]:,}", f"{r[2]:.2f}", f"{r[3]:.2f}", f"{r[4]:.2f}",
              f"{r[2] + r[3] + r[4]:.2f}", f"{r[5]:.0f}", f"{r[6]:,}",
              "" if r[7] is None else f"{r[7]:.2f}"] for r in rows]
    title = (f"CPU seconds per scan, pre-processing options {json.dumps(options)}, "
             f"{args.distance} distance, curves up to L = {args.level:g} mm")
    if args.markdown:
        print(provenance(argv))
        print()
        print(title + ".")
        print()
        print(md_table(header, table, "lrrrrrrrr"))
    else:
        print(title)
        for row in table:
            print("  " + " | ".join(f"{h}: {v}" for h, v in zip(header, row)))


if __name__ == "__main__":
    main()
