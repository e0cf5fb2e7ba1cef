"""curves: K level curves of N samples up to L -> results/curves/{scan}.zarr."""

import json
from pathlib import Path

import numpy as np
from _helpers import log_to, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.curves import CriticalLevel  # noqa: E402
from facegeo.io import read_mesh  # noqa: E402
from facegeo.pipeline import CanonicalScan, CurveOptions, face_from_canonical, scan_attrs  # noqa: E402
from facegeo.store import write_face  # noqa: E402

row = dict(smk.params.scan)
scan = row["scan_id"]
cfg = dict(smk.params.curves)
summary = json.loads(Path(smk.input.summary).read_text())
with np.load(smk.input.arrays) as z:
    canonical = CanonicalScan(
        mesh=read_mesh(smk.input.mesh), distance=z["distance"], frame=z["frame"],
        nose_tip=z["nose_tip"], landmarks=summary["landmarks"],
        critical=CriticalLevel(summary["critical_level"], summary["critical_vertex"],
                               summary["critical_kind"], np.asarray(summary["critical_point"])))
level = json.loads(Path(smk.input.max_level).read_text())["max_level"]
options = CurveOptions(n_levels=int(cfg["levels"]), n_samples=int(cfg["points"]),
                       max_level=cfg["max_level"], distance=cfg["distance"],
                       extraction=cfg["extraction"])
with step(f"level curves ({cfg['extraction']})", f"scan {scan}"):
    face = face_from_canonical(canonical, options, max_level=level,
                               preprocessing=json.loads(Path(smk.input.preprocess).read_text()))
face.attrs = {**scan_attrs(smk.input.source, scan, row["subject"], row["expression"]),
              **face.attrs}
write_face(smk.output.store, face)
print(f"scan {scan}: {face.n_levels} levels x {face.n_samples} points up to {level:.2f} mm")
