"""data (synthetic | morphable): generate the scans, then write the normalised scan table."""

from pathlib import Path

from _helpers import log_to, step, write_scan_table

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.data.manifest import read_manifest  # noqa: E402
from facegeo.data.range_scanner import scanner_from_config  # noqa: E402

ds = dict(smk.params.dataset)
out = Path(smk.output.generated)
where = "metric.train.scanner" if smk.rule == "metric_train_data" else "dataset.scanner"
scanner = scanner_from_config(ds.get("scanner"), where)
with step("data", f"{ds['kind']} data set"):
    if ds["kind"] == "synthetic":
        from facegeo.data.synthetic import generate_synth

        generate_synth(out, ds["subjects"], ds["expressions"], ds["seed"],
                       n_vertices=ds["n_vertices"], scanner=scanner, show_progress=False)
    else:
        from facegeo.data.morphable import generate_morph

        generate_morph(smk.input.model[0], out, ds["subjects"], ds["expressions"], ds["seed"],
                       n_modes=ds.get("n_modes"), scanner=scanner, show_progress=False)
    table = read_manifest(out / "manifest.csv")
    write_scan_table(smk.output.scans, table, str(out / "manifest.csv"))
print(f"{len(table)} scans of {table['subject'].nunique()} subjects written to {out}")
