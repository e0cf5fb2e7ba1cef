"""curves: K level curves of N samples up to L -> results/curves/{scan}.zarr.

Levels beyond where a scan's curves break are missing (`Face.valid`); a scan with fewer valid
levels than curves.min_levels, or whose input was rejected, becomes a rejection marker."""

import json
from pathlib import Path

import numpy as np
from _helpers import log_to, per_scan

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.curves import CriticalLevel  # noqa: E402
from facegeo.io import read_mesh  # noqa: E402
from facegeo.pipeline import (CanonicalScan, CurveOptions, default_min_levels,  # noqa: E402
                              face_from_canonical, scan_attrs)
from facegeo.store import write_face  # noqa: E402

row = dict(smk.params.scan)
scan = row["scan_id"]
cfg = dict(smk.params.curves)
with per_scan(smk, scan, smk.params.on_scan_error) as job:
    job.upstream(smk.input.summary, smk.input.preprocess)
    job.step = "curves"
    summary = json.loads(Path(smk.input.summary).read_text())
    with np.load(smk.input.arrays) as z:
        canonical = CanonicalScan(
            mesh=read_mesh(smk.input.mesh), distance=z["distance"], frame=z["frame"],
            nose_tip=z["nose_tip"], landmarks=summary["landmarks"],
            critical=CriticalLevel(summary["critical_level"], summary["critical_vertex"],
                                   summary["critical_kind"], np.asarray(summary["critical_point"])))
    level = json.loads(Path(smk.input.max_level).read_text())["max_level"]
    min_levels = cfg.get("min_levels")
    if min_levels is None:
        min_levels = default_min_levels(int(cfg["levels"]))
    options = CurveOptions(n_levels=int(cfg["levels"]), n_samples=int(cfg["points"]),
                           max_level=cfg["max_level"], distance=cfg["distance"],
                           extraction=cfg["extraction"], min_levels=int(min_levels))
    preprocessing = json.loads(Path(smk.input.preprocess).read_text())
    face = face_from_canonical(canonical, options, max_level=level, preprocessing=preprocessing)
    face.attrs = {**scan_attrs(smk.input.source, scan, row["subject"], row["expression"]),
                  "units": preprocessing.get("units"), **face.attrs}
    write_face(smk.output.store, face)
    print(f"scan {scan}: {face.n_valid} of {face.n_levels} levels valid x {face.n_samples} "
          f"points up to {level:.2f} mm")
