"""preprocess: one scan -> cleaned, hole-filled, regular mesh + summary."""

from _helpers import log_to, step, write_json

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.io import read_mesh, write_mesh  # noqa: E402
from facegeo.preprocess import PreprocessOptions, preprocess  # noqa: E402

scan = smk.wildcards.scan
with step("read", f"scan {scan}"):
    mesh = read_mesh(smk.input.scan)
with step("preprocess", f"scan {scan}"):
    clean, summary = preprocess(mesh, PreprocessOptions(**smk.params.options))
summary = {"scan_id": scan, "source": str(smk.input.scan), **summary}
write_mesh(smk.output.mesh, clean)
write_json(smk.output.summary, summary)
print(f"scan {scan}: {mesh.n_vertices} -> {clean.n_vertices} vertices")
