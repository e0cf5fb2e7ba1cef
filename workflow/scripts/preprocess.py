"""preprocess: one scan -> units converted to mm, cleaned, hole-filled, regular mesh + summary.

A scan that cannot be used (unreadable, units that fit no face, no face) is rejected
(`_helpers.per_scan`): its outputs become rejection markers and the run goes on."""

from _helpers import log_to, per_scan, write_json

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.io import read_mesh, write_mesh  # noqa: E402
from facegeo.preprocess import PreprocessOptions, preprocess  # noqa: E402
from facegeo.units import resolve_units  # noqa: E402

scan = smk.wildcards.scan
with per_scan(smk, scan, smk.params.on_scan_error) as job:
    job.step = "read"
    mesh = read_mesh(smk.input.scan)
    job.step = "units"
    mesh_mm, units = resolve_units(mesh, smk.params.units)
    job.step = "preprocess"
    clean, summary = preprocess(mesh_mm, PreprocessOptions(**smk.params.options))
    summary = {"scan_id": scan, "source": str(smk.input.scan), "units": units, **summary}
    write_mesh(smk.output.mesh, clean)
    write_json(smk.output.summary, summary)
    print(f"scan {scan}: {mesh.n_vertices} -> {clean.n_vertices} vertices "
          f"(units {units['unit']}, x{units['factor']:g})")
