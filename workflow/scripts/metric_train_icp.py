"""metric_train_icp: ICP baseline distances of training pairs, for fusion: every genuine
pair and a uniform random subsample of the impostor pairs within the fit's cross-validation
folds (facegeo.eval.metric_learning.cv_folds: those pairs get an out-of-fold fitted distance) -> the pairs,
and the mean and standard deviation over the impostor pairs (z-normalisation of the ICP
score). With baseline.mode registered the training scans are registered to the evaluated
set's reference surface (the `reference` input) and compared by their depth grids
(facegeo.eval.registered), the distance the test pairs get."""

import numpy as np
from _helpers import log_to, step, write_json

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from threadpoolctl import threadpool_limits  # noqa: E402

from facegeo.eval.icp import BaselineParams, pair_distance, prepare  # noqa: E402
from facegeo.eval.registered import Reference, pair_matrix, params_from_options, register  # noqa: E402
from facegeo.eval.metric_learning import cv_folds  # noqa: E402
from facegeo.io.meshes import read_mesh  # noqa: E402
from facegeo.io.tables import read_table  # noqa: E402
from facegeo.workflow.jobs import frame_paths, train_root, train_statuses  # noqa: E402

# the training scans that got a frame (their canonical meshes), in the training table's order
table = read_table(smk.input.scans, all_text=True)
framed = set(train_statuses(smk.input.batches)[0])
ids = [str(s) for s in table["scan_id"] if str(s) in framed]
subjects = dict(zip(table["scan_id"].astype(str), table["subject"].astype(str)))
root = train_root(smk.wildcards.rr)


def canonical_mesh(scan):
    return read_mesh(frame_paths(root, scan)["canonical_mesh"])


i, j = np.triu_indices(len(ids), k=1)
sub = np.array([subjects[s] for s in ids])
fold = {s: f for f, held in enumerate(cv_folds(sub, int(smk.params.folds), int(smk.params.seed)))
        for s in held}
genuine = sub[i] == sub[j]
within = np.array([fold[a] == fold[b] for a, b in zip(sub[i], sub[j])], dtype=bool)
imp = np.flatnonzero(~genuine & within)
rng = np.random.default_rng(int(smk.params.seed))
pick = np.sort(np.r_[np.flatnonzero(genuine),
                     rng.choice(imp, size=min(int(smk.params.pairs), len(imp)), replace=False)])
options = dict(smk.params.options)
needed = sorted({ids[i[p]] for p in pick} | {ids[j[p]] for p in pick})
if options.get("mode", "pairwise") == "registered":
    icp_params, reg_params = params_from_options(options)
    with np.load(smk.input.reference) as z:
        reference = Reference.from_arrays(z, name=str(smk.input.reference))
    grids = [register(canonical_mesh(scan), reference, icp_params, reg_params,
                      name=f"training scan {scan}") for scan in needed]
    with step("baseline distances", f"{len(pick)} training pairs"), threadpool_limits(1):
        matrix = pair_matrix(np.array([g.z for g in grids]), np.array([g.valid for g in grids]),
                             reference.z)
    at = {s: k for k, s in enumerate(needed)}
    d = np.array([matrix[at[ids[i[p]]], at[ids[j[p]]]] for p in pick])
else:
    options.pop("block_size", None)
    params = BaselineParams(**options)
    prepared = {}
    for scan in needed:
        with step("baseline (read and prepare mesh)", f"training scan {scan}"):
            prepared[scan] = prepare(canonical_mesh(scan), params)
    with step("baseline distances", f"{len(pick)} training pairs"):
        d = np.array([pair_distance(prepared[ids[i[p]]], prepared[ids[j[p]]], params)
                      for p in pick])
gen = genuine[pick]
write_json(smk.output.json, {"mean": float(d[~gen].mean()), "std": float(d[~gen].std(ddof=1)),
                             "n_pairs": int((~gen).sum()), "n_genuine": int(gen.sum()),
                             "n_impostor_pairs": int((~genuine).sum()),
                             "sample": "every genuine training pair and uniform random "
                                       "training impostor pairs within the fit's "
                                       "cross-validation folds",
                             "seed": int(smk.params.seed), "baseline": options,
                             "pairs": [{"a": ids[i[p]], "b": ids[j[p]], "distance": float(v),
                                        "genuine": bool(g)}
                                       for p, v, g in zip(pick, d, gen)]})
print(f"baseline ({options.get('mode', 'pairwise')}) on {int(gen.sum())} genuine and "
      f"{int((~gen).sum())} impostor training pairs: "
      f"impostor mean {d[~gen].mean():.4g} mm, sd {d[~gen].std(ddof=1):.4g} mm")
