"""curves: K level curves of N samples up to L -> results/curves/{scan}.zarr."""

import json
from pathlib import Path

import numpy as np
from _helpers import log_to, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.curves import extract_curves  # noqa: E402
from facegeo.io import read_mesh  # noqa: E402
from facegeo.store import sha256_file, write_face  # noqa: E402

row = dict(smk.params.scan)
scan = row["scan_id"]
cfg = dict(smk.params.curves)
mesh = read_mesh(smk.input.mesh)
with np.load(smk.input.arrays) as z:
    distance, frame, nose_tip = z["distance"], z["frame"], z["nose_tip"]
level = json.loads(Path(smk.input.max_level).read_text())["max_level"]
with step(f"level curves ({cfg['extraction']})", f"scan {scan}"):
    face = extract_curves(mesh, distance, level, n_levels=int(cfg["levels"]),
                          n_samples=int(cfg["points"]), method=cfg["extraction"])
face.attrs = {
    "scan_id": scan, "subject": row["subject"], "expression": row["expression"],
    "source": {"path": str(smk.input.source), "sha256": sha256_file(smk.input.source)},
    "nose_tip": nose_tip, "frame": frame,
    "parameters": {**cfg, **face.attrs},
    "preprocessing": json.loads(Path(smk.input.preprocess).read_text()),
}
write_face(smk.output.store, face)
print(f"scan {scan}: {face.n_levels} levels x {face.n_samples} points up to {level:.2f} mm")
