"""karcher_batch: the scans of a batch of leave-one-out subjects (rule mean_loo) to every
subject's mean; to their own subject's, the mean without them."""

from pathlib import Path

import numpy as np
import pandas as pd
from _helpers import geodesic_params, log_to, metric_or_weights, read_faces, read_table, step, write_csv

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.geometry.face_space import pairwise_distances  # noqa: E402
from facegeo.eval.recognition import leave_one_out_mean_distances  # noqa: E402
from facegeo.io.store import read_face  # noqa: E402

scans = read_table(smk.input.scans, all_text=True)
loo = {}  # scan id -> its leave-one-out mean, in its subject's folder (this batch's)
for folder in smk.params.loo:
    for store in sorted(Path(folder).glob("*.zarr")):
        loo[store.name[: -len(".zarr")]] = store
probes = scans[scans["scan_id"].isin(loo)].reset_index(drop=True)  # subjects with >= 2 scans
means = [read_face(p) for p in smk.params.means]
subjects = [m.attrs["subject"] for m in means]
faces = read_faces(smk.input.faces, probes["scan_id"].tolist())
loo_means = [read_face(loo[s]) for s in probes["scan_id"]]
w = metric_or_weights(smk, faces)
params = geodesic_params(smk.params.geodesic)
n, s = len(faces), len(means)
with step("distances to the means", f"{n} scans x {s} subjects"):
    everything = faces + means + loo_means
    to_means = pairwise_distances(everything, np.arange(n), n + np.arange(s), w,
                                  params=params, show_progress=False).total
    # each scan against its own leave-one-out mean: the diagonal of a (n x n) block
    own = np.array([pairwise_distances([faces[i], loo_means[i]], [0], [1], w, params=params,
                                       show_progress=False).total[0, 0] for i in range(n)])
    table = leave_one_out_mean_distances(to_means, own, probes["subject"], subjects)
out = pd.DataFrame(table, columns=subjects)
out.insert(0, "subject", probes["subject"].to_numpy())
out.insert(0, "scan_id", probes["scan_id"].to_numpy())
write_csv(smk.output.csv, out)
print(f"{n} probes against {s} subject means (own subject: leave-one-out means)")
