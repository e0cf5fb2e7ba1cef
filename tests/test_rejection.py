"""Rejected scans: markers (facegeo.workflow.rejection), the per-scan guard of the batches
(facegeo.workflow.jobs.scan_guard), and the choice of one max_level for a data set."""

from __future__ import annotations

import json

import numpy as np
import pytest

from facegeo.core.errors import ConfigError, LandmarkError, LevelCurveError
from facegeo.curves.pipeline import choose_max_level, default_min_levels
from facegeo.workflow.jobs import max_level_from_summaries
from facegeo.workflow.rejection import (MARKER_FILE, read_rejection, rejected_table, rejection_reason,
                               write_rejected)
from facegeo.io.store import write_face


def test_markers_round_trip_for_files_and_folders(tmp_path):
    files = [tmp_path / "a.ply", tmp_path / "a.json", tmp_path / "a.npz"]
    folders = [tmp_path / "a.zarr"]
    content = write_rejected(files, folders, "a", "read", "bad\nfile:  truncated")
    assert content["reason"] == "bad file: truncated"
    for path in (*files, *folders):
        assert read_rejection(path) == content
    assert (tmp_path / "a.zarr" / MARKER_FILE).is_file()
    # real outputs are not markers
    (tmp_path / "real.json").write_text(json.dumps({"scan_id": "a", "rejected": True}))
    assert read_rejection(tmp_path / "real.json") is None
    assert read_rejection(tmp_path / "missing.json") is None
    from test_face_space import synthetic_face

    assert read_rejection(write_face(tmp_path / "real.zarr", synthetic_face(0))) is None
    table = rejected_table([content])
    assert table.to_dict("records") == [{"scan_id": "a", "step": "read",
                                         "reason": "bad file: truncated"}]


def test_reasons_name_unexpected_exceptions():
    assert rejection_reason(LandmarkError("x.ply: no nose")) == "x.ply: no nose"
    assert rejection_reason(ValueError("odd\nvalue")) == "unexpected ValueError: odd value"


def test_scan_guard_rejects_passes_on_and_stops(tmp_path):
    from facegeo.workflow.jobs import scan_guard

    quiet = dict(log=lambda *_: None)
    outputs = [tmp_path / "s.ply", tmp_path / "s.json", tmp_path / "s.zarr"]
    with scan_guard("s", outputs, **quiet) as job:
        job.step = "frame"
        outputs[0].write_text("half written")
        raise LandmarkError("s.ply: no nose found")
    for path in outputs:
        assert read_rejection(path)["step"] == "frame"
    from facegeo.workflow.jobs import outputs_digest

    assert job.status == {"scan_id": "s", "status": "rejected", "step": "frame",
                          "reason": "s.ply: no nose found", "digest": outputs_digest(outputs)}
    # a later stage passes the marker on, whatever its own step
    later = [tmp_path / "t.zarr"]
    with scan_guard("s", later, **quiet) as job:
        job.upstream(outputs[1])
        raise AssertionError("not reached")
    assert read_rejection(later[0]) == read_rejection(outputs[1])
    assert job.status["step"] == "frame"
    # a bug (not a FacegeoError) rejects too, its type in the reason
    with scan_guard("u", [tmp_path / "u.json"], **quiet) as job:
        job.step = "curves"
        np.zeros(2)[5]
    assert read_rejection(tmp_path / "u.json")["reason"].startswith("unexpected IndexError")
    # on_scan_error: stop fails the job, writing nothing
    with pytest.raises(RuntimeError, match="scan v: preprocess failed: LandmarkError"):
        with scan_guard("v", [tmp_path / "v.json"], "stop", **quiet) as job:
            job.step = "preprocess"
            raise LandmarkError("no nose")
    assert not (tmp_path / "v.json").exists()
    with scan_guard("w", [tmp_path / "w.json"], **quiet) as job:
        (tmp_path / "w.json").write_text("{}")
    assert job.status == {"scan_id": "w", "status": "ok", "step": "", "reason": "",
                          "digest": outputs_digest([tmp_path / "w.json"])}
    assert job.status["digest"] != outputs_digest([tmp_path / "missing.json"])


def test_max_level_auto_is_a_coverage_percentile():
    per_scan = {f"s{i}": 100.0 + i for i in range(20)}
    per_scan["short"] = 57.4  # one scan cut short must not cut every face
    choice = choose_max_level(per_scan, "auto", 0.95)
    # 21 scans: ceil(0.95 * 21) = 20 must reach L: the second smallest level
    assert choice["max_level"] == 100.0 and choice["n_reaching"] == 20
    assert choice["short_scans"] == ["short"]
    assert choose_max_level(per_scan, "auto", 1.0)["max_level"] == 57.4  # the old minimum
    fixed = choose_max_level(per_scan, 80.0)
    assert fixed["max_level"] == 80.0 and fixed["short_scans"] == ["short"] and not fixed["auto"]
    assert choose_max_level({}, "auto")["max_level"] is None
    assert choose_max_level({"a": 90.0}, "auto")["max_level"] == 90.0
    # exact coverage: at least the fraction reaches L, and a larger L would not
    rng = np.random.default_rng(0)
    for n in (1, 2, 7, 19, 20, 40, 181):
        levels = {str(i): float(v) for i, v in enumerate(rng.uniform(40, 130, n))}
        L = choose_max_level(levels, "auto", 0.95)["max_level"]
        values = np.array(list(levels.values()))
        assert (values >= L).sum() >= 0.95 * n
        above = values[values > L]
        if len(above):
            assert (values >= above.min()).sum() < 0.95 * n
    with pytest.raises(ConfigError):
        choose_max_level(per_scan, "auto", 0.0)
    assert default_min_levels(20) == 10 and default_min_levels(5) == 3 and default_min_levels(1) == 1


def _summary(path, scan, level):
    path.write_text(json.dumps({"scan_id": scan, "largest_valid_level": level}))
    return path


def test_max_level_from_summaries_skips_markers_and_handles_few_scans(tmp_path):
    levels = [101.0, 57.4, 120.0, 99.5, 110.0]
    paths = [_summary(tmp_path / f"s{i}.json", f"s{i}", v) for i, v in enumerate(levels)]
    # a rejected scan's marker: it takes no part, even though it would be the minimum
    paths.append(tmp_path / "r.json")
    write_rejected([paths[-1]], [], "r", "frame", "no nose tip")
    choice = max_level_from_summaries(paths, "auto", 0.8)
    # 5 accepted scans: ceil(0.8 * 5) = 4 must reach L -> the second smallest, 99.5
    assert choice["n_scans"] == 5 and choice["max_level"] == 99.5
    assert choice["short_scans"] == ["s1"] and "r" not in choice["per_scan"]
    assert choice == choose_max_level(dict(zip([f"s{i}" for i in range(5)], levels)), "auto", 0.8)
    assert max_level_from_summaries(paths, "auto", 1.0)["max_level"] == 57.4
    assert max_level_from_summaries(paths, "auto", 0.2)["max_level"] == 120.0
    # a fixed number is used as given; the scans below it are listed
    fixed = max_level_from_summaries(paths, 100.0, 0.95)
    assert fixed["max_level"] == 100.0 and fixed["short_scans"] == ["s1", "s3"]
    # too few scans: one accepted scan gives its own level; none gives no L under auto
    assert max_level_from_summaries(paths[:1] + paths[-1:], "auto")["max_level"] == 101.0
    none = max_level_from_summaries(paths[-1:], "auto")
    assert none["max_level"] is None and none["n_scans"] == 0 and none["n_reaching"] == 0
    assert max_level_from_summaries([], 80.0)["max_level"] == 80.0
    with pytest.raises(ConfigError, match="auto_coverage"):
        max_level_from_summaries(paths, "auto", 1.5)


def test_max_level_from_summaries_names_a_bad_summary(tmp_path):
    good = _summary(tmp_path / "a.json", "a", 90.0)
    bad = tmp_path / "b.json"
    bad.write_text('{"scan_id": "b"}')
    with pytest.raises(LevelCurveError, match="b.json.*largest_valid_level"):
        max_level_from_summaries([good, bad], "auto")
    bad.write_text("not json")
    with pytest.raises(LevelCurveError, match="b.json"):
        max_level_from_summaries([good, bad], "auto")
    _summary(bad, "b", float("nan"))
    with pytest.raises(LevelCurveError, match="b.json.*finite"):
        max_level_from_summaries([good, bad], "auto")
    _summary(bad, "a", 80.0)
    with pytest.raises(LevelCurveError, match="second summary of scan 'a'"):
        max_level_from_summaries([good, bad], "auto")
    with pytest.raises(LevelCurveError, match="missing.json"):
        max_level_from_summaries([good, tmp_path / "missing.json"], "auto")
