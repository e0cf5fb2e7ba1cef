"""metric_train_icp: ICP baseline distances of a uniform random subsample of training
impostor pairs -> their mean and standard deviation (z-normalisation of the ICP score for
fusion)."""

import json
from pathlib import Path

import numpy as np
from _helpers import log_to, step, write_json

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.baseline import BaselineParams, pair_distance, prepare  # noqa: E402
from facegeo.io import read_mesh  # noqa: E402
from facegeo.store import read_faces  # noqa: E402

summary = json.loads(Path(smk.input.summary).read_text())
ids = list(summary["processed"])
faces_dir = Path(smk.input.meshes)
store = faces_dir.parent / "faces.zarr"
subjects = {f.attrs["scan_id"]: f.attrs["subject"] for f in read_faces(store)}
i, j = np.triu_indices(len(ids), k=1)
imp = np.flatnonzero([subjects[ids[a]] != subjects[ids[b]] for a, b in zip(i, j)])
rng = np.random.default_rng(int(smk.params.seed))
pick = np.sort(rng.choice(imp, size=min(int(smk.params.pairs), len(imp)), replace=False))
options = dict(smk.params.options)
options.pop("block_size", None)
params = BaselineParams(**options)
needed = sorted({ids[i[p]] for p in pick} | {ids[j[p]] for p in pick})
prepared = {}
for scan in needed:
    with step("baseline (read and prepare mesh)", f"training scan {scan}"):
        prepared[scan] = prepare(read_mesh(faces_dir / f"{scan}.ply"), params)
with step("baseline distances", f"{len(pick)} training impostor pairs"):
    d = np.array([pair_distance(prepared[ids[i[p]]], prepared[ids[j[p]]], params)
                  for p in pick])
write_json(smk.output.json, {"mean": float(d.mean()), "std": float(d.std(ddof=1)),
                             "n_pairs": int(len(pick)), "n_impostor_pairs": int(len(imp)),
                             "sample": "uniform random training impostor pairs",
                             "seed": int(smk.params.seed), "baseline": options})
print(f"ICP on {len(pick)} of {len(imp)} training impostor pairs: mean {d.mean():.4g} mm, "
      f"sd {d.std(ddof=1):.4g} mm")
