"""report: results/report.html, self-contained, headline numbers first."""

import json
from pathlib import Path

from _helpers import log_to, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.report import write_report  # noqa: E402

summary = json.loads(Path(smk.input.summary).read_text())
captions = dict(smk.params.captions)
figures = [(p, captions.get(p, Path(p).stem)) for p in smk.input.figures]
with step("report", str(smk.output.html)):
    write_report(smk.output.html, summary, dict(smk.params.config), figures)
