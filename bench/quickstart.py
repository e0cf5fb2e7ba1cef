"""The first run a new user makes, timed: a fresh clone, a fresh venv, the README's install
command, then the workflow's configs from a clean ``results/``.

For each revision (``REV``, default ``HEAD``; ``--compare OLD ...`` adds older ones, run in the
same invocation so that old and new see the same machine):

1. ``git clone`` of this repository into a temporary folder, ``git checkout REV``;
2. ``python3 -m venv .venv`` and the README's install command ``.venv/bin/pip install -e .``
   (``--lock``: ``pip install -r requirements.lock`` then ``pip install --no-deps -e .``;
   ``--installer uv``: ``pip install uv`` then the same with ``uv pip``, from an empty uv
   cache), timed; ``--venv PATH`` skips both and runs every revision in that venv instead,
   with the clone first on ``PYTHONPATH``;
3. per config (``--configs default smoke``; ``default`` is the Snakefile's own config, any
   other name is ``config/<name>.yaml``), from a clean folder (no ``results/``, ``logs/``,
   ``benchmarks/``, ``.snakemake/``): ``snakemake --cores all [--configfile ...]``, timed. The
   configs run in turn, each config for every revision before the next config.

What is recorded for each run:

- ``wall_s``; ``cpu_s``: user + system CPU of Snakemake and everything it started (``wait4``);
- ``snakemake_cpu_s``: the Snakemake process's own CPU (DAG, scheduling, input functions,
  benchmark sampling), and ``jobs_cpu_s``: the CPU of every job's process tree. Both come from
  a ``sitecustomize`` hook put on ``PYTHONPATH`` for the run only, which records each Python
  process's start, end and ``os.times()`` at exit (with its rule, wildcards and threads when
  it is a Snakemake job): exact, where Snakemake's benchmark files sample CPU once a second
  for 30 s and then every 30 s, so that they miss up to 30 s of a long job;
- per rule: jobs, the benchmark files' wall (``s``) and CPU (``cpu_time``) sums, and the
  hook's exact CPU and start-up (process start to the job's first line of work is not
  visible from outside; ``--startup`` measures the imports instead, below);
- the schedule: ``idle_core_s`` = cores x wall - CPU (what the cores did not do); the
  critical path, the longest chain of dependent jobs (from ``snakemake --detailed-summary``
  after the run), by the jobs' wall times and by their CPU over their threads (what the
  chain would take on idle cores); ``threads_busy_s``: how long the run had k threads' worth
  of jobs running (k = 0 .. cores), and each job's start, end and CPU (``timeline``);
- the installed packages (``pip list``), the machine's core count and load average, and a
  speed probe before and after each run (CPU seconds of a fixed pure-Python loop: on a shared
  host the same work takes more CPU time when the host is busy).

``--repeat N`` runs every config N times, the revisions alternating within each round (the
machine's speed drifts between minutes); every round's wall time is listed and the other
figures are the median round's. A fresh clone's first round also compiles the kernels
(numba's cache is per clone): list ``default`` first, or read the median of three.

``--startup`` adds, per workflow script and revision, the CPU a fresh interpreter spends on
the script's top-level imports (with Snakemake's script preamble), median of three.

Usage::

    python bench/quickstart.py                                # HEAD, default and smoke
    python bench/quickstart.py --compare HEAD~3 --configs default smoke --lock \\
        --json out.json --markdown
    python bench/quickstart.py --venv .venv --configs smoke   # no install: run times only

The script uses the standard library only (it runs before anything is installed).
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
KEY_PACKAGES = ("numpy", "scipy", "numba", "llvmlite", "open3d-cpu", "pandas", "zarr",
                "matplotlib", "snakemake", "potpourri3d", "plotly")
RUN_PATHS = ("results", "logs", "benchmarks", ".snakemake")

# Written into a folder of its own and put first on PYTHONPATH for a run: every Python
# process of the run (Snakemake, each job's script, helpers) appends one JSON line at exit.
HOOK = r'''
import atexit, json, os, sys, time

_LOG = os.environ.get("QUICKSTART_PROCESS_LOG")


def _start():
    try:
        with open("/proc/self/stat") as fh:
            ticks = int(fh.read().rsplit(")", 1)[1].split()[19])
        with open("/proc/stat") as fh:
            boot = next(int(l.split()[1]) for l in fh if l.startswith("btime"))
        return boot + ticks / os.sysconf("SC_CLK_TCK")
    except Exception:
        return time.time()


def _record():
    t = os.times()
    rec = {"pid": os.getpid(), "ppid": os.getppid(), "start": _START, "end": time.time(),
           "user": t.user, "system": t.system, "children_user": t.children_user,
           "children_system": t.children_system, "argv": [str(a) for a in sys.argv[:2]]}
    smk = getattr(sys.modules.get("__main__"), "snakemake", None)
    if smk is not None and hasattr(smk, "rule"):
        try:
            rec["rule"] = str(smk.rule)
            rec["wildcards"] = {str(k): str(v) for k, v in smk.wildcards.items()}
            rec["threads"] = int(smk.threads)
            rec["log"] = [str(x) for x in smk.log]
        except Exception:
            pass
    fd = os.open(_LOG, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, (json.dumps(rec) + "\n").encode())
    finally:
        os.close(fd)


if _LOG:
    _START = _start()
    atexit.register(_record)
'''


# ---------------------------------------------------------------------------- helpers


def log(msg: str) -> None:
    print(f"[quickstart {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def timed(cmd: list[str], cwd: Path, env: dict | None = None, out: Path | None = None) -> dict:
    """Run `cmd`, stdout and stderr to `out`; wall time and the CPU of its whole process tree
    (``wait4``: the child and every descendant it waited for)."""
    t0 = time.perf_counter()
    with open(out or os.devnull, "w") as fh:
        proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=fh, stderr=subprocess.STDOUT)
        _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    return {"rc": proc.returncode, "wall_s": round(time.perf_counter() - t0, 2),
            "cpu_s": round(usage.ru_utime + usage.ru_stime, 2)}


def git(*args: str, cwd: Path = REPO) -> str:
    return subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True,
                          text=True).stdout.strip()


def load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


# ---------------------------------------------------------------------------- install


def install(clone: Path, python: str, lock: bool, no_cache: bool, logdir: Path,
            installer: str = "pip") -> dict:
    """A fresh ``.venv`` in the clone and the README's install command, timed.

    ``installer="uv"``: ``pip install uv`` into the venv, then ``uv pip install`` (the same
    arguments), with an empty uv cache of its own (a new machine's first install).
    """
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    env.pop("VIRTUAL_ENV", None)
    if no_cache:
        env["PIP_NO_CACHE_DIR"] = "1"
    pip = [str(clone / ".venv/bin/pip")]
    steps = [[python, "-m", "venv", ".venv"]]
    prefix = ""
    if installer == "uv":
        steps += [pip + ["install", "uv"]]
        pip = [str(clone / ".venv/bin/uv"), "pip"]
        env["UV_CACHE_DIR"] = str(logdir / "uv-cache")
        prefix = "pip install uv && uv "
    if lock and (clone / "requirements.lock").exists():
        steps += [pip + ["install", "-r", "requirements.lock"],
                  pip + ["install", "--no-deps", "-e", "."]]
        how = f"{prefix}pip install -r requirements.lock && {prefix.split('&& ')[-1]}pip " \
              "install --no-deps -e ."
    else:
        steps += [pip + ["install", "-e", "."]]
        how = f"{prefix}pip install -e ." + (" (no requirements.lock at this revision)"
                                              if lock else "")
    result = {"command": how, "wall_s": 0.0, "cpu_s": 0.0, "rc": 0, "pip_cache": not no_cache}
    for k, cmd in enumerate(steps):
        r = timed(cmd, clone, env, logdir / f"install_{k}.log")
        result["wall_s"] = round(result["wall_s"] + r["wall_s"], 2)
        result["cpu_s"] = round(result["cpu_s"] + r["cpu_s"], 2)
        if r["rc"] != 0:
            result["rc"] = r["rc"]
            raise SystemExit(f"install failed ({' '.join(cmd)}): see {logdir}/install_{k}.log")
    return result


def packages(venv: Path) -> dict[str, str]:
    out = subprocess.run([str(venv / "bin/python"), "-m", "pip", "list", "--format=json"],
                         capture_output=True, text=True, check=True).stdout
    return {p["name"].lower(): p["version"] for p in json.loads(out)}


# ---------------------------------------------------------------------------- benchmarks


_RULE_RE = re.compile(r"^\s*(?:rule|checkpoint)\s+(\w+)\s*:", re.M)


def benchmark_patterns(clone: Path) -> dict[str, str]:
    """rule -> benchmark path pattern, read off the Snakefile and workflow/rules/*.smk (the
    first quoted string after a rule's ``benchmark:``)."""
    out = {}
    files = [clone / "Snakefile", *sorted((clone / "workflow/rules").glob("*.smk"))]
    for f in files:
        if not f.exists():
            continue
        text = f.read_text()
        starts = [(m.start(), m.group(1)) for m in _RULE_RE.finditer(text)] + [(len(text), None)]
        for (a, name), (b, _) in zip(starts, starts[1:]):
            m = re.search(r"benchmark:\s*\n?\s*[\"']([^\"']+)[\"']", text[a:b])
            if m:
                out.setdefault(name, m.group(1))
    return out


def pattern_regex(pattern: str) -> re.Pattern:
    parts = re.split(r"(\{[^}]+\})", pattern)
    rx = "".join("[^/]+" if p.startswith("{") else re.escape(p) for p in parts)
    return re.compile(rx.replace("[^/]+", "(?:[^/]+)") + "$")


def read_benchmarks(workdir: Path, patterns: dict[str, str]) -> list[dict]:
    """Every benchmark file below workdir/benchmarks: path, rule (the most specific pattern
    that matches, else the path's first folder below the stage root), wall ``s``, ``cpu_time``."""
    # most literal characters first: means/_all.tsv is mean_all's, not mean_subject's
    regexes = sorted(((len(re.sub(r"\{[^}]+\}", "", p)), rule, pattern_regex(p))
                      for rule, p in patterns.items()), key=lambda x: (-x[0], x[1]))
    rows = []
    for f in sorted((workdir / "benchmarks").rglob("*.tsv")):
        rel = f.relative_to(workdir).as_posix()
        lines = [ln.split("\t") for ln in f.read_text().splitlines() if ln.strip()]
        if len(lines) < 2:
            continue
        rec = dict(zip(lines[0], lines[-1]))
        rule = next((r for _, r, rx in regexes if rx.match(rel)), None)
        if rule is None:
            rule = Path(rel).parts[2] if len(Path(rel).parts) > 3 else Path(rel).stem
        rows.append({"path": rel, "rule": rule, "s": _num(rec.get("s")),
                     "cpu_time": _num(rec.get("cpu_time"))})
    return rows


def _num(x) -> float | None:
    try:
        return float(x)
    except (TypeError, ValueError):
        return None


# ---------------------------------------------------------------------------- schedule


def read_processes(path: Path) -> list[dict]:
    if not path.exists():
        return []
    return [json.loads(ln) for ln in path.read_text().splitlines() if ln.strip()]


def read_summary(text: str) -> tuple[dict[str, str], dict[str, set]]:
    """Jobs and their dependencies from ``snakemake --detailed-summary`` (one row per output
    file: output, date, rule, log files, input files, ...). A job is named by its rule and
    first log file; returns output file -> job, and job -> the input files it read."""
    producer, inputs = {}, defaultdict(set)
    lines = text.splitlines()
    if not lines or not lines[0].startswith("output_file"):
        return {}, {}
    for ln in lines[1:]:
        cells = ln.split("\t")
        if len(cells) < 5:
            continue
        job = f"{cells[2]}|{cells[3].split(',')[0]}"
        producer[cells[0]] = job
        inputs[job].update(x for x in cells[4].split(",") if x)
    return producer, inputs


def critical_path(jobs: list[dict], producer: dict, inputs: dict, key: str) -> dict | None:
    """The longest chain of dependent jobs, each job counted `key` seconds ("wall": the hook's
    start to end; "cpu": its CPU over its threads, what it would take on idle cores): no
    schedule on any number of cores finishes the run faster than this."""
    dur = {}
    for j in jobs:
        name = f"{j['rule']}|{(j.get('log') or [''])[0]}"
        if key == "wall":
            dur[name] = j["end"] - j["start"]
        else:
            dur[name] = _cpu(j) / max(1, j.get("threads", 1))
    if not dur:
        return None
    preds = {job: {producer[f] for f in files if f in producer} - {job}
             for job, files in inputs.items()}
    best, via = {}, {}
    order = list(dur)
    for _ in range(len(order) + 1):  # relax until stable (a DAG: at most its depth rounds)
        changed = False
        for job in order:
            p = max(preds.get(job, ()), key=lambda q: best.get(q, 0.0), default=None)
            value = dur[job] + (best.get(p, 0.0) if p is not None else 0.0)
            if best.get(job) != value:
                best[job], via[job], changed = value, p, True
        if not changed:
            break
    end = max(best, key=best.get)
    chain, job = [], end
    while job is not None and job in dur:
        chain.append({"job": job, "s": round(dur[job], 2)})
        job = via.get(job)
    return {"s": round(best[end], 2), "chain": chain[::-1]}


def _cpu(j: dict) -> float:
    return j["user"] + j["system"] + j["children_user"] + j["children_system"]


def schedule(jobs: list[dict], t0: float, t1: float, cores: int) -> dict:
    """Intervals of the run by the number of jobs (weighted by their threads) running."""
    events = sorted([(j["start"], j.get("threads", 1)) for j in jobs]
                    + [(j["end"], -j.get("threads", 1)) for j in jobs])
    level, last, by_level = 0, t0, defaultdict(float)
    for t, d in events:
        t = min(max(t, t0), t1)
        by_level[min(level, cores)] += t - last
        level, last = level + d, t
    by_level[min(level, cores)] += max(0.0, t1 - last)
    return {"threads_busy_s": {str(k): round(v, 2) for k, v in sorted(by_level.items())}}


# ---------------------------------------------------------------------------- startup


def startup(clone: Path, python: Path, env: dict, repeats: int = 3) -> dict[str, float]:
    """Per workflow script: median CPU seconds of a fresh interpreter running Snakemake's
    script preamble imports and the script's top-level imports."""
    out = {}
    scripts = clone / "workflow/scripts"
    for f in sorted(scripts.glob("*.py")):
        if f.name.startswith("_"):
            continue
        tree = ast.parse(f.read_text())
        imports = [ast.unparse(n) for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))
                   and not (isinstance(n, ast.ImportFrom) and n.module == "__future__")]
        code = ("import sys, pickle, os\nsys.path.insert(0, %r)\n"
                "from snakemake.logging import logger\nfrom snakemake.iocontainers import Snakemake\n"
                % str(scripts)) + "\n".join(imports) + \
            "\nt = os.times()\nprint(t.user + t.system)\n"
        times = []
        for _ in range(repeats):
            r = subprocess.run([str(python), "-c", code], cwd=clone, env=env, capture_output=True,
                               text=True)
            if r.returncode != 0:
                times = [float("nan")]
                break
            times.append(float(r.stdout.split()[-1]))
        out[f.stem] = round(statistics.median(times), 3)
    return out


# ---------------------------------------------------------------------------- runs


def config_args(clone: Path, name: str) -> list[str]:
    if name == "default":
        return []
    path = Path(name) if name.endswith((".yaml", ".yml")) else Path("config") / f"{name}.yaml"
    if not (clone / path).exists():
        raise SystemExit(f"config {name!r}: {clone / path} does not exist at this revision")
    return ["--configfile", str(path)]


def speed_probe(n: int = 1_000_000) -> float:
    """CPU seconds of a fixed pure-Python loop (median of three): the machine's speed just
    before and after a run, so that drift between runs (a shared host) shows."""
    times = []
    for _ in range(3):
        t0 = time.process_time()
        acc = 0
        for i in range(n):
            acc += i * i % 7
        times.append(time.process_time() - t0)
    return round(statistics.median(times), 3)


def run_config(clone: Path, venv: Path, name: str, cores: str, env: dict, logdir: Path,
               hookdir: Path) -> dict:
    """One config from a clean folder: ``snakemake --cores CORES [--configfile ...]``."""
    for p in RUN_PATHS:
        shutil.rmtree(clone / p, ignore_errors=True)
    plog = logdir / f"processes_{name}.jsonl"
    plog.unlink(missing_ok=True)
    env = dict(env, QUICKSTART_PROCESS_LOG=str(plog),
               PYTHONPATH=os.pathsep.join(filter(None, [str(hookdir), env.get("PYTHONPATH")])))
    cmd = [str(venv / "bin/snakemake"), "--cores", cores, *config_args(clone, name)]
    load0 = load()
    probe0 = speed_probe()
    log(f"{clone.name}: {' '.join(cmd[1:])} (load {load0}, speed probe {probe0} s)")
    t_start = time.time()
    r = timed(cmd, clone, env, logdir / f"snakemake_{name}.log")
    t_end = time.time()
    probe1 = speed_probe()
    procs = read_processes(plog)
    smk = [p for p in procs if "rule" not in p and p["ppid"] == os.getpid()]
    jobs = [p for p in procs if "rule" in p]
    ncores = os.cpu_count() if cores == "all" else int(cores)
    result = {"config": name, "command": " ".join(["snakemake", *cmd[1:]]), **r,
              "load_before": load0, "load_after": load(), "cores": ncores,
              "speed_probe_s": [probe0, probe1],
              "n_jobs": len(jobs), "snakemake_cpu_s": None, "jobs_cpu_s": None}
    if smk:
        s = smk[-1]
        result["snakemake_cpu_s"] = round(s["user"] + s["system"], 2)
    if jobs:
        result["jobs_cpu_s"] = round(sum(_cpu(j) for j in jobs), 2)
    result["idle_core_s"] = round(ncores * r["wall_s"] - r["cpu_s"], 2)
    bench = read_benchmarks(clone, benchmark_patterns(clone))
    rules = defaultdict(lambda: {"jobs": 0, "bench_s": 0.0, "bench_cpu_s": 0.0, "cpu_s": 0.0,
                                 "threads": 1})
    for b in bench:
        row = rules[b["rule"]]
        row["jobs"] += 1
        row["bench_s"] += b["s"] or 0.0
        row["bench_cpu_s"] += b["cpu_time"] or 0.0
    for j in jobs:
        row = rules[j["rule"]]
        row["cpu_s"] += _cpu(j)
        row["threads"] = max(row["threads"], j.get("threads", 1))
    result["rules"] = {k: {kk: round(vv, 2) if isinstance(vv, float) else vv
                           for kk, vv in v.items()} for k, v in sorted(rules.items())}
    result["bench_s"] = round(sum(b["s"] or 0 for b in bench), 2)
    result["bench_cpu_s"] = round(sum(b["cpu_time"] or 0 for b in bench), 2)
    if jobs:
        result.update(schedule(jobs, t_start, t_end, ncores))
        result["timeline"] = [{"rule": j["rule"], "wildcards": j.get("wildcards", {}),
                               "threads": j.get("threads", 1),
                               "start": round(j["start"] - t_start, 2),
                               "end": round(j["end"] - t_start, 2),
                               "cpu_s": round(_cpu(j), 2)}
                              for j in sorted(jobs, key=lambda j: j["start"])]
    if r["rc"] == 0 and jobs:
        env.pop("QUICKSTART_PROCESS_LOG")
        dag = subprocess.run([str(venv / "bin/snakemake"), "--detailed-summary",
                              *config_args(clone, name)], cwd=clone, env=env,
                             capture_output=True, text=True)
        producer, inputs = read_summary(dag.stdout)
        for key in ("wall", "cpu"):
            result[f"critical_path_{key}"] = critical_path(jobs, producer, inputs, key)
    result["digests"] = digests(clone / "results", clone)
    return result


def digests(folder: Path, clone: Path) -> dict[str, str]:
    """SHA-256 of every file below `folder`, with the clone's path replaced by ``<clone>``
    (the scan tables and stores record absolute paths), to compare the revisions' results.
    What still differs between revisions of the same results: the commit in the provenance
    (``recognition/summary.json``, ``report.html``) and timings (``metric/fitted.json``)."""
    import hashlib

    out, root = {}, str(clone).encode()
    if folder.exists():
        for f in sorted(folder.rglob("*")):
            if f.is_file() and f.name != ".snakemake_timestamp":
                data = f.read_bytes().replace(root, b"<clone>")
                out[f.relative_to(folder).as_posix()] = hashlib.sha256(data).hexdigest()
    return out


def prepare_revision(rev: str, args, root: Path) -> dict:
    sha = git("rev-parse", "--verify", f"{rev}^{{commit}}", cwd=Path(args.repo))
    label = f"{rev}@{sha[:8]}"
    n = len([p for p in root.iterdir() if p.name != "hook"])
    clone = root / f"{n + 1:02d}-{sha[:8]}" / "facegeo"
    logdir = clone.parent / "logs"
    logdir.mkdir(parents=True)
    log(f"clone {label}")
    subprocess.run(["git", "clone", "--quiet", "--no-checkout", str(args.repo), str(clone)],
                   check=True)
    subprocess.run(["git", "checkout", "--quiet", sha], cwd=clone, check=True)
    env = dict(os.environ)
    env.pop("VIRTUAL_ENV", None)
    env.pop("PYTHONPATH", None)
    rec = {"rev": rev, "commit": sha, "subject": git("log", "-1", "--format=%s", sha,
                                                    cwd=Path(args.repo)),
           "clone": str(clone), "runs": {}}
    if args.venv:
        venv = Path(args.venv).resolve()
        env["PYTHONPATH"] = str(clone)
        rec["install"] = None
    else:
        log(f"{label}: install ({args.installer}{', lock' if args.lock else ''})")
        venv = clone / ".venv"
        rec["install"] = install(clone, args.python, args.lock, args.no_cache, logdir,
                                 args.installer)
        log(f"{label}: installed in {rec['install']['wall_s']} s")
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    rec["venv"] = str(venv)
    rec["packages"] = packages(venv)
    rec["_env"], rec["_logdir"] = env, logdir
    return rec


def _file_list(names: list[str], shown: int = 8) -> str:
    """The first `shown` file names, then how many more (the JSON has them all)."""
    if not names:
        return "none"
    more = len(names) - shown
    return ", ".join(names[:shown]) + (f" and {more} more" if more > 0 else "")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rev", nargs="?", default="HEAD", help="revision to time (default HEAD)")
    ap.add_argument("--compare", nargs="+", default=[], metavar="REV",
                    help="older revisions run beside it in the same invocation")
    ap.add_argument("--configs", nargs="*", default=["default", "smoke"],
                    help="default (the Snakefile's config) and/or names of config/<name>.yaml; "
                         "none: the install only")
    ap.add_argument("--lock", action="store_true",
                    help="install from requirements.lock (then the project with --no-deps)")
    ap.add_argument("--installer", choices=("pip", "uv"), default="pip",
                    help="pip (default), or uv: pip install uv, then uv pip install, with an "
                         "empty uv cache")
    ap.add_argument("--venv", help="run in this existing venv (no install), clone on PYTHONPATH")
    ap.add_argument("--cores", default="all", help="snakemake --cores (default all)")
    ap.add_argument("--python", default="python3", help="interpreter for the venv")
    ap.add_argument("--no-cache", action="store_true", help="pip without its cache (PIP_NO_CACHE_DIR)")
    ap.add_argument("--repo", default=str(REPO), help="repository to clone (default this one)")
    ap.add_argument("--workdir", help="folder for the clones (default a temporary one)")
    ap.add_argument("--keep", action="store_true", help="keep the clones and venvs")
    ap.add_argument("--startup", action="store_true", help="time each script's imports")
    ap.add_argument("--repeat", type=int, default=1,
                    help="rounds of every config (revisions alternating within a round); the "
                         "figures are those of the round with the median wall time")
    ap.add_argument("--json", help="write every figure to this JSON file")
    ap.add_argument("--markdown", action="store_true", help="print Markdown tables")
    args = ap.parse_args(argv)

    root = Path(args.workdir or tempfile.mkdtemp(prefix="facegeo-quickstart-")).resolve()
    root.mkdir(parents=True, exist_ok=True)
    hookdir = root / "hook"
    hookdir.mkdir(exist_ok=True)
    (hookdir / "sitecustomize.py").write_text(HOOK)
    out = {"machine": {"cores": os.cpu_count(), "platform": platform.platform(),
                       "python": subprocess.run([args.python, "--version"], capture_output=True,
                                                text=True).stdout.strip(),
                       "load_start": load()},
           "options": {k: v for k, v in vars(args).items() if k not in ("json", "markdown")},
           "revisions": []}
    try:
        revs = [prepare_revision(r, args, root) for r in [args.rev, *args.compare]]
        for name in args.configs:
            for k in range(max(1, args.repeat)):
                for rec in revs:
                    r = run_config(Path(rec["clone"]), Path(rec["venv"]), name, args.cores,
                                   rec["_env"], rec["_logdir"], hookdir)
                    rec.setdefault("rounds", {}).setdefault(name, []).append(
                        {"wall_s": r["wall_s"], "cpu_s": r["cpu_s"], "rc": r["rc"]})
                    rec.setdefault("_all", {}).setdefault(name, []).append(r)
                    log(f"{rec['rev']}: {name} (round {k + 1}): rc {r['rc']}, {r['wall_s']} s "
                        f"wall, {r['cpu_s']} s CPU")
            for rec in revs:  # the round with the median wall time (the lower one of two)
                runs = sorted(rec["_all"][name], key=lambda r: r["wall_s"])
                rec["runs"][name] = runs[(len(runs) - 1) // 2]
        if args.startup:
            for rec in revs:
                rec["startup_cpu_s"] = startup(Path(rec["clone"]), Path(rec["venv"]) / "bin/python",
                                               rec["_env"])
        for rec in revs:
            rec.pop("_env"), rec.pop("_logdir"), rec.pop("_all", None)
        out["machine"]["load_end"] = load()
        out["revisions"] = revs
        compare_results(out)
    finally:
        if not args.keep and not args.workdir:
            shutil.rmtree(root, ignore_errors=True)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    print(markdown(out) if args.markdown else summary(out))
    return 0 if all(r["rc"] == 0 for rec in out["revisions"] for r in rec["runs"].values()) else 1


def compare_results(out: dict) -> None:
    """Per config, the result files whose bytes differ from the first revision's."""
    first = out["revisions"][0]
    for rec in out["revisions"][1:]:
        for name, run in rec["runs"].items():
            a, b = first["runs"][name]["digests"], run["digests"]
            run["differs_from_first"] = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


# ---------------------------------------------------------------------------- output


def _fmt_s(s) -> str:
    if s is None:
        return "-"
    m, sec = divmod(float(s), 60)
    return f"{int(m)} min {sec:.0f} s" if m else f"{sec:.1f} s"


def summary(out: dict) -> str:
    lines = [f"{out['machine']['cores']} cores, load {out['machine']['load_start']} -> "
             f"{out['machine'].get('load_end')}"]
    for rec in out["revisions"]:
        ins = rec["install"]
        lines.append(f"{rec['rev']} ({rec['commit'][:8]}): install "
                     f"{_fmt_s(ins['wall_s']) if ins else 'reused venv'}")
        for name, r in rec["runs"].items():
            lines.append(f"  {name}: rc {r['rc']}, {_fmt_s(r['wall_s'])} wall, {r['cpu_s']} s CPU "
                         f"(snakemake {r['snakemake_cpu_s']}, jobs {r['jobs_cpu_s']}), "
                         f"{r['n_jobs']} jobs, idle {r['idle_core_s']} core-s, critical path "
                         f"{(r.get('critical_path_wall') or {}).get('s')} s wall, "
                         f"{(r.get('critical_path_cpu') or {}).get('s')} s CPU")
    return "\n".join(lines)


def markdown(out: dict) -> str:
    revs = out["revisions"]
    m = out["machine"]
    from _markdown import provenance

    lines = [provenance(), "", f"Machine: {m['cores']} cores, {m['python']}, load average {m['load_start']} at "
             f"the start, {m.get('load_end')} at the end.", ""]
    head = "| | " + " | ".join(f"`{r['rev']}` ({r['commit'][:8]})" for r in revs) + " |"
    lines += [head, "|---" * (len(revs) + 1) + "|"]

    def row(label, values):
        lines.append(f"| {label} | " + " | ".join(values) + " |")

    row("install", [f"{_fmt_s(r['install']['wall_s'])} ({r['install']['command']})"
                    if r["install"] else "reused venv" for r in revs])
    for name in revs[0]["runs"]:
        runs = [r["runs"].get(name, {}) for r in revs]
        row(f"**{name}** wall", [f"**{_fmt_s(x.get('wall_s'))}** (rc {x.get('rc')})" for x in runs])
        rounds = [r.get("rounds", {}).get(name, []) for r in revs]
        if max(len(x) for x in rounds) > 1:
            row(f"{name} wall of every round (the median's figures below)",
                [", ".join(_fmt_s(x["wall_s"]) for x in rs) for rs in rounds])
        row(f"{name} speed probe before / after (CPU s of a fixed loop)",
            [" / ".join(str(v) for v in x.get("speed_probe_s", [])) or "-" for x in runs])
        row(f"{name} CPU, all processes", [f"{x.get('cpu_s')} s" for x in runs])
        row(f"{name} CPU, snakemake / jobs", [f"{x.get('snakemake_cpu_s')} / {x.get('jobs_cpu_s')} s"
                                              for x in runs])
        row(f"{name} benchmark files: wall / cpu_time", [f"{x.get('bench_s')} / {x.get('bench_cpu_s')} s"
                                                         for x in runs])
        row(f"{name} jobs", [str(x.get("n_jobs")) for x in runs])
        row(f"{name} idle core-s", [str(x.get("idle_core_s")) for x in runs])
        row(f"{name} critical path: jobs' wall / CPU per thread",
            [f"{(x.get('critical_path_wall') or {}).get('s')} / "
             f"{(x.get('critical_path_cpu') or {}).get('s')} s" for x in runs])
        row(f"{name} time with k threads busy", [", ".join(f"{k}: {v:.0f} s" for k, v in
                                                          x.get("threads_busy_s", {}).items())
                                                for x in runs])
        if len(revs) > 1:
            row(f"{name} result files differing from the first",
                ["-"] + [_file_list(x.get("differs_from_first", [])) for x in runs[1:]])
    lines.append("")
    for name in revs[0]["runs"]:
        lines += [f"Per rule, {name} (jobs; benchmark wall / cpu_time; exact CPU of the jobs):", ""]
        lines += ["| rule | " + " | ".join(f"`{r['rev']}`" for r in revs) + " |",
                  "|---" * (len(revs) + 1) + "|"]
        names = sorted({k for r in revs for k in r["runs"].get(name, {}).get("rules", {})},
                       key=lambda k: -revs[0]["runs"][name].get("rules", {}).get(k, {}).get("cpu_s", 0))
        for k in names:
            cells = []
            for r in revs:
                v = r["runs"].get(name, {}).get("rules", {}).get(k)
                cells.append(f"{v['jobs']}; {v['bench_s']:.0f} / {v['bench_cpu_s']:.0f}; "
                             f"{v['cpu_s']:.1f} s" if v else "-")
            row(k, cells)
        lines.append("")
    if any("startup_cpu_s" in r for r in revs):
        lines += ["Start-up CPU of each script's imports (s, median of 3):", "",
                  "| script | " + " | ".join(f"`{r['rev']}`" for r in revs) + " |",
                  "|---" * (len(revs) + 1) + "|"]
        for k in sorted({k for r in revs for k in r.get("startup_cpu_s", {})}):
            row(k, [str(r.get("startup_cpu_s", {}).get(k, "-")) for r in revs])
        lines.append("")
    pk = [r["packages"] for r in revs]
    lines += ["Packages: " + ", ".join(
        f"{p} {'/'.join(sorted({x.get(p, '-') for x in pk}))}" for p in KEY_PACKAGES)]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
