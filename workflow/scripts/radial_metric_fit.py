"""radial_metric_fit: the per-angle weights fitted on the training scans' radial faces
(restored by the PCA model under radial.restore pca), with the impostor statistics of the
equal-weight and fitted radial distances (facegeo.eval.radial_metric) ->
results/metric/radial_fitted.json."""

from _helpers import log_to, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.eval.radial_metric import fit_radial_metric_file, write_radial_metric  # noqa: E402
from facegeo.io.store import read_radial_faces  # noqa: E402
from facegeo.workflow.jobs import train_statuses  # noqa: E402
from facegeo.workflow.radial import restore_faces  # noqa: E402

_, skipped = train_statuses(smk.input.batches)
faces = restore_faces(read_radial_faces(smk.input.faces), smk.input.get("model"))
cfg = dict(smk.params.metric)
with step("radial fit", f"{len(faces)} training faces"):
    pairs = smk.params.radial["train_pairs"]
    doc = fit_radial_metric_file(faces, [f.attrs["subject"] for f in faces],
                                 n_folds=int(cfg["folds"]), seed=int(cfg["seed"]),
                                 max_pairs=None if pairs is None else int(pairs))
doc["training"].update(dataset=dict(smk.params.train), skipped=skipped,
                       store=str(smk.input.faces), options=faces[0].attrs["parameters"],
                       restored=int(sum(f.attrs["n_restored"]["total"] for f in faces)))
write_radial_metric(smk.output.metric, doc)
print(f"fitted on {len(faces)} training faces, lambda {doc['lambda']:g}; impostor stats "
      f"{doc['impostor_stats']}")
