"""bench/quickstart.py: what it reads off a run (benchmark files, the process records, the
jobs' dependencies) on small hand-made runs whose answers are known."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
spec = importlib.util.spec_from_file_location("quickstart", ROOT / "bench" / "quickstart.py")
qs = importlib.util.module_from_spec(spec)
spec.loader.exec_module(qs)


def _job(rule, log, start, end, cpu, threads=1):
    return {"rule": rule, "log": [log], "start": start, "end": end, "user": cpu, "system": 0.0,
            "children_user": 0.0, "children_system": 0.0, "threads": threads}


def test_benchmark_files_go_to_the_most_specific_rule(tmp_path):
    patterns = qs.benchmark_patterns(ROOT)
    assert patterns["mean_all"] == "benchmarks/{rr}/means/_all.tsv"
    head = "s\th:m:s\tmax_rss\tmax_vms\tmax_uss\tmax_pss\tio_in\tio_out\tmean_load\tcpu_time\n"
    for rel, s in {"means/_all.tsv": 3.0, "means/batches/0.tsv": 5.0,
                   "means/loo/batches/0.tsv": 7.0, "baseline/0_1.tsv": 11.0}.items():
        f = tmp_path / "benchmarks/results" / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(head + f"{s}\t0:00:03\t1\t1\t1\t1\t0\t0\t50\t{s / 2}\n")
    rows = {Path(r["path"]).relative_to("benchmarks/results").as_posix(): r
            for r in qs.read_benchmarks(tmp_path, patterns)}
    assert rows["means/_all.tsv"]["rule"] == "mean_all"
    assert rows["means/batches/0.tsv"]["rule"] == "mean_subject"
    assert rows["means/loo/batches/0.tsv"]["rule"] == "mean_loo"
    assert rows["baseline/0_1.tsv"]["rule"] == "baseline_block"
    assert rows["baseline/0_1.tsv"]["cpu_time"] == 5.5


def test_critical_path_follows_the_longest_chain():
    # a -> b -> d and a -> c -> d; c is the long branch
    summary = "\n".join([
        "output_file\tdate\trule\tlog-file(s)\tinput-file(s)\tshellcmd\tstatus\tplan",
        "a.out\tx\ta\tlogs/a.log\t\t-\tok\tno update",
        "b.out\tx\tb\tlogs/b.log\ta.out\t-\tok\tno update",
        "c.out\tx\tc\tlogs/c.log\ta.out\t-\tok\tno update",
        "d.out\tx\td\tlogs/d.log\tb.out,c.out\t-\tok\tno update",
    ])
    producer, inputs = qs.read_summary(summary)
    assert producer["c.out"] == "c|logs/c.log"
    jobs = [_job("a", "logs/a.log", 0, 2, 2), _job("b", "logs/b.log", 2, 3, 1),
            _job("c", "logs/c.log", 2, 12, 20, threads=2), _job("d", "logs/d.log", 12, 13, 1)]
    wall = qs.critical_path(jobs, producer, inputs, "wall")
    assert wall["s"] == pytest.approx(13.0)
    assert [c["job"].split("|")[0] for c in wall["chain"]] == ["a", "c", "d"]
    cpu = qs.critical_path(jobs, producer, inputs, "cpu")
    assert cpu["s"] == pytest.approx(2 + 10 + 1)  # c: 20 s of CPU on 2 threads


def test_schedule_counts_busy_threads():
    jobs = [_job("a", "a", 0, 10, 10), _job("b", "b", 5, 15, 10, threads=2)]
    busy = qs.schedule(jobs, 0.0, 20.0, cores=2)["threads_busy_s"]
    # 0-5: 1 thread; 5-10: 3 threads, counted as all 2 cores; 10-15: 2; 15-20: none
    assert busy == {"0": 5.0, "1": 5.0, "2": 10.0}
