"""sweep_run: the whole pipeline for one combination, as its own Snakemake run."""

import subprocess
import sys
from pathlib import Path

import yaml
from _helpers import log_to

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821


def merge(base, extra):
    out = dict(base)
    for k, v in extra.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


workdir = Path(smk.params.workdir)
workdir.mkdir(parents=True, exist_ok=True)
cfg = merge(dict(smk.params.base), dict(smk.params.values))
cfg_path = workdir / "config.yaml"
cfg_path.write_text(yaml.safe_dump(cfg, sort_keys=False))
print(f"combination {dict(smk.params.values)} -> {cfg_path}", flush=True)
cmd = [sys.executable, "-m", "snakemake", "--snakefile", str(smk.params.snakefile),
       "--directory", str(workdir.resolve()), "--configfile", str(cfg_path.resolve()),
       "--cores", str(smk.threads), "--rerun-incomplete"]
print(" ".join(cmd), flush=True)
result = subprocess.run(cmd, stdout=sys.stdout, stderr=sys.stdout)
if result.returncode != 0:
    raise RuntimeError(f"sweep combination {dict(smk.params.values)} failed "
                       f"(exit {result.returncode}); see {smk.log[0]} and {workdir}/logs/")
