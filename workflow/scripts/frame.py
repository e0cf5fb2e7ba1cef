"""frame: canonical frame, surface distance from the nose tip, largest valid level."""

import numpy as np
from _helpers import log_to, save_npz, step, write_json

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo._open3d import open3d  # noqa: E402
from facegeo.curves import critical_level  # noqa: E402
from facegeo.io import read_mesh, write_mesh  # noqa: E402
from facegeo.landmarks import canonical_frame  # noqa: E402
from facegeo.surface_distance import surface_distance  # noqa: E402

# the symmetry plane is fitted with open3d ICP, whose multi-threaded reductions vary in the
# last bits from run to run; one thread makes the frame (and everything after it) reproducible
open3d().utility.set_max_threads(1)

scan = smk.wildcards.scan
mesh = read_mesh(smk.input.mesh)
with step("nose tip and canonical frame", f"scan {scan}"):
    frame, info = canonical_frame(mesh, nose_tip=smk.params.nose_tip, details=True)
canonical = mesh.transformed(frame)
with step(f"surface distance ({smk.params.distance})", f"scan {scan}"):
    distance = surface_distance(canonical, np.zeros(3), method=smk.params.distance)
with step("critical level", f"scan {scan}"):
    crit = critical_level(canonical, distance)
write_mesh(smk.output.mesh, canonical)
save_npz(smk.output.arrays, distance=distance, frame=frame, nose_tip=np.asarray(info["nose_tip"]))
write_json(smk.output.summary, {
    "scan_id": scan, "nose_tip": info["nose_tip"], "frame": frame,
    "landmarks": {k: v for k, v in info.items() if k != "nose_tip"},
    "nose_tip_given": smk.params.nose_tip is not None,
    "distance_method": smk.params.distance,
    "critical_level": float(crit.level), "critical_kind": crit.kind,
    "critical_description": crit.describe(),
    "largest_valid_level": float(smk.params.safety * crit.level),
})
print(f"scan {scan}: critical level {crit.level:.2f} mm ({crit.describe()})")
