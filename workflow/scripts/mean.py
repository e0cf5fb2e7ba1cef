"""mean_all: the Karcher mean of all subjects' means (their stores: params.stores, written by
the mean_subject batches)."""

from _helpers import geodesic_params, log_to, metric_or_weights, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.workflow.jobs import write_mean  # noqa: E402
from facegeo.geometry.karcher import karcher_mean  # noqa: E402
from facegeo.io.store import read_face  # noqa: E402
from facegeo.core.tolerances import CURVE_LOG_TOL  # noqa: E402

label = smk.params.label
stores = list(smk.params.stores)
faces = [read_face(p) for p in stores]
members = [f.attrs.get("subject", str(p)) for f, p in zip(faces, stores)]
k = dict(smk.params.karcher)
with step("Karcher mean", label):
    result = karcher_mean(faces, metric_or_weights(smk, faces), tol=k["tol"],
                          max_iter=k["max_iter"], max_halvings=k["max_halvings"],
                          exp_steps=k["exp_steps"],
                          params=geodesic_params(smk.params.geodesic, tol=CURVE_LOG_TOL))
write_mean({"store": smk.output.store, "mesh": smk.output.mesh,
            "summary": smk.output.summary}, result, label, members)
print(f"{label}: {len(members)} faces, {result.iterations} iterations, converged "
      f"{result.converged}, variance {result.variance[0]:.4g} -> {result.variance[-1]:.4g}")
