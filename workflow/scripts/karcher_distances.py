"""karcher_distances: the karcher_batch tables, one row per scan of a subject of 2 or more
scans, in the accepted scans' order -> results/recognition/karcher_distances.csv."""

from _helpers import log_to, read_table, write_csv

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.workflow.jobs import gather_karcher_tables  # noqa: E402

scans = read_table(smk.input.scans, all_text=True)
table = gather_karcher_tables([read_table(p, all_text=True) for p in smk.input.batches],
                              scans["scan_id"].tolist(), smk.params.subjects)
write_csv(smk.output.csv, table)
print(f"{len(table)} probes from {len(smk.input.batches)} batches")
