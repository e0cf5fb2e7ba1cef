"""Range scans at a few grid pitches: points, CPU to make, face seen, nose tip hidden.

Makes `--scans` range scans (`facegeo.data.range_scanner`, default settings but the yaw and
pitch ranges given here) of morphable-model faces when the ICT-FaceKit extract is at
`--model` (subjects 1..N of seed 0, expressions cycled through neutral, smile, open,
surprise, shout), else of synthetic faces (the six expressions cycled), at each grid pitch
of `--pitches`, and prints per pitch: points per scan (median, min-max), rays cast, CPU
seconds to make one scan (the face and its scan, `time.process_time`, median; open3d is
imported before), the fraction of the clean face's area seen (mean, min) and how many scans
have the nose tip hidden. The same subjects, expressions and draws at every pitch (the pose
does not depend on the pitch).

    python bench/range_scans.py --scans 10 --pitches 0.6,0.8,1.2
    python bench/range_scans.py --scans 10 --markdown          # the table of docs/benchmarks.md
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from _markdown import provenance, table as md_table

DEFAULT_MODEL = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "ict-facekit" \
    / "ict_face_region.npz"
MORPH_EXPRESSIONS = ("neutral", "smile", "open", "surprise", "shout")


def _pair(text):
    lo, hi = (float(x) for x in text.split(","))
    return lo, hi


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scans", type=int, default=10, help="scans per pitch (default 10)")
    ap.add_argument("--pitches", default="0.6,0.8,1.2",
                    help="grid pitches, mm, comma-separated (default 0.6,0.8,1.2)")
    ap.add_argument("--yaw", type=_pair, default=(-30.0, 30.0), metavar="LO,HI",
                    help="yaw range, degrees (default -30,30; write --yaw=-30,30)")
    ap.add_argument("--pitch", type=_pair, default=(-10.0, 10.0), metavar="LO,HI",
                    help="pitch range, degrees (default -10,10)")
    ap.add_argument("--model", type=Path, default=DEFAULT_MODEL,
                    help="morphable-model file (default: the ICT-FaceKit extract beside the "
                         "repository); synthetic faces when it is not there")
    ap.add_argument("--markdown", action="store_true", help="print the table as markdown")
    args = ap.parse_args(argv)

    from facegeo.core._open3d import open3d
    from facegeo.data.range_scanner import RangeScannerSettings

    open3d()
    pitches = [float(p) for p in args.pitches.split(",")]
    if args.model.is_file():
        from facegeo.data.morphable import load_model, morph_scan

        model = load_model(args.model)
        source = f"morphable ({args.model.name})"

        def make(i, s):
            e = MORPH_EXPRESSIONS[i % len(MORPH_EXPRESSIONS)]
            return morph_scan(model, 0, i + 1, e, scanner=s)[0]
    else:
        from facegeo.data.synthetic import EXPRESSIONS, synth_scan

        source = "synthetic"

        def make(i, s):
            return synth_scan(0, i + 1, EXPRESSIONS[i % len(EXPRESSIONS)], scanner=s)[0]

    rows = []
    for p in pitches:
        s = RangeScannerSettings(yaw=args.yaw, pitch=args.pitch, grid_pitch=p)
        make(0, s)                                         # warm-up
        points, rays, cpu, seen, hidden, yaws = [], [], [], [], 0, []
        for i in range(args.scans):
            t0 = time.process_time()
            r = make(i, s)
            cpu.append(time.process_time() - t0)
            points.append(r.mesh.n_vertices)
            rays.append(r.rays)
            seen.append(r.face_visible)
            hidden += not r.nose_visible
            yaws.append(abs(float(r.angles[0])))
        rows.append([f"{p:g}", f"{int(np.median(points)):,} ({min(points):,}-{max(points):,})",
                     f"{int(np.median(rays)):,}", f"{np.median(cpu):.2f}",
                     f"{np.mean(seen):.2f} ({min(seen):.2f})", f"{hidden} / {args.scans}",
                     f"{max(yaws):.0f}"])
    header = ["grid pitch (mm)", "points per scan, median (min-max)", "rays per scan",
              "CPU per scan (s)", "face seen, mean (min)", "nose tip hidden",
              "largest yaw, absolute (deg)"]
    title = (f"{args.scans} range scans per pitch of {source} faces, yaw {args.yaw[0]:g} to "
             f"{args.yaw[1]:g}, pitch {args.pitch[0]:g} to {args.pitch[1]:g} degrees")
    if args.markdown:
        print(provenance(argv))
        print()
        print(title + ".")
        print()
        print(md_table(header, rows, "rrrrrrr"))
    else:
        print(title)
        for row in rows:
            print("  " + " | ".join(f"{h}: {v}" for h, v in zip(header, row)))


if __name__ == "__main__":
    main()
