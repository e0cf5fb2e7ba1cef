"""frame: canonical frame, surface distance from the nose tip, largest valid level.

A rejected input is passed on; a scan whose frame cannot be found is rejected."""

import json
from pathlib import Path

import numpy as np
from _helpers import log_to, per_scan, save_npz, write_json

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.io import read_mesh  # noqa: E402
from facegeo.io import write_mesh  # noqa: E402
from facegeo.pipeline import canonicalise  # noqa: E402

scan = smk.wildcards.scan
with per_scan(smk, scan, smk.params.on_scan_error) as job:
    job.upstream(smk.input.preprocess, smk.input.mesh)
    job.step = "frame"
    factor = json.loads(Path(smk.input.preprocess).read_text()).get("units", {}).get("factor", 1.0)
    nose_tip = smk.params.nose_tip
    if nose_tip is not None:  # manifest nose tips are in the scan file's units
        nose_tip = np.asarray(nose_tip, dtype=np.float64) * factor
    mesh = read_mesh(smk.input.mesh)
    canonical = canonicalise(mesh, nose_tip=nose_tip, distance=smk.params.distance)
    crit = canonical.critical
    write_mesh(smk.output.mesh, canonical.mesh)
    save_npz(smk.output.arrays, distance=canonical.distance, frame=canonical.frame,
             nose_tip=canonical.nose_tip)
    write_json(smk.output.summary, {
        "scan_id": scan, "nose_tip": canonical.nose_tip, "frame": canonical.frame,
        "landmarks": canonical.landmarks, "distance_method": smk.params.distance,
        "critical_level": float(crit.level), "critical_kind": crit.kind,
        "critical_vertex": int(crit.vertex), "critical_point": crit.point,
        "critical_description": crit.describe(),
        "largest_valid_level": float(smk.params.safety * crit.level),
    })
    print(f"scan {scan}: critical level {crit.level:.2f} mm ({crit.describe()})")
