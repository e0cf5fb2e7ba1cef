"""Figures (PNG + PDF, deterministic) and the self-contained HTML report."""

import base64
import json
import re

import numpy as np
import pandas as pd
import pytest

from facegeo.viz import figures
from facegeo.viz import report
from facegeo.core.errors import ReportError
from facegeo.eval.recognition import evaluate
from facegeo.viz.report import headline_rows, write_report
from helpers import grid_mesh

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def bump_mesh(n=12, bump=10.0):
    """A 100 x 120 mm sheet with a Gaussian bump of `bump` mm, n x n vertices."""
    return grid_mesh(np.linspace(-50, 50, n), np.linspace(-60, 60, n),
                     z=lambda x, y: bump * np.exp(-(x ** 2 + y ** 2) / 800))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A tiny fake run: two methods evaluated on seeded matrices, with all figures."""
    tmp = tmp_path_factory.mktemp("run")
    rng = np.random.default_rng(0)
    subjects = np.repeat(["s01", "s02", "s03", "s04"], 3)
    expressions = np.tile(["neutral", "smile", "frown"], 4)
    scans = pd.DataFrame({"scan_id": [f"{s}_{e}" for s, e in zip(subjects, expressions)],
                          "subject": subjects, "expression": expressions})
    same = subjects[:, None] == subjects[None, :]
    summary, cmcs, rocs, mats = {}, {}, {}, {}
    for name, gap in (("geodesic", 1.0), ("icp", 0.2)):
        d = rng.uniform(0, 1, (12, 12)) + gap * ~same
        d = np.triu(d, 1)
        d = d + d.T
        summary[name], cmcs[name], rocs[name], _ = evaluate(d, scans)
        mats[name] = d
    (tmp / "summary.json").write_text(json.dumps(summary))
    v, t = bump_mesh()
    pts = np.stack([np.stack([r * np.cos(s), 1.2 * r * np.sin(s), np.full_like(s, 5.0)], 1)
                    for r in (10, 20, 30)
                    for s in [np.linspace(0, 2 * np.pi, 40, endpoint=False)]])
    figs = {
        "distance matrix": figures.distance_matrix_figure(mats["geodesic"], scans, tmp / "dm")[0],
        "CMC": figures.cmc_figure(cmcs, tmp / "cmc.png")[0],
        "ROC": figures.roc_figure(rocs, tmp / "roc",
                                  eers={k: s["eer"] for k, s in summary.items()})[0],
        "path": figures.surfaces_figure([(v, t), bump_mesh(bump=15)], tmp / "path",
                                        energy=[5, 3, 2.5, 2.4], titles=["t=0", "t=1"])[0],
        "deformation": figures.deformation_figure((v, t), np.linalg.norm(v, axis=1),
                                                  tmp / "deform")[0],
        "means": figures.means_figure([(v, t)] * 2, bump_mesh(bump=12), tmp / "means")[0],
        "curves": figures.curves_figure((v, t), pts, tmp / "curves")[0],
        "preprocess": figures.preprocess_figure((v, t), bump_mesh(n=8), tmp / "pre")[0],
    }
    return tmp, summary, figs


def test_figures_write_png_and_pdf(run):
    tmp, _, figs = run
    for path in figs.values():
        assert path.suffix == ".png"
        assert path.read_bytes()[:8] == PNG_MAGIC
        pdf = path.with_suffix(".pdf")
        assert pdf.read_bytes()[:5] == b"%PDF-"
    assert not list(tmp.glob(".*"))  # no temporary files left


def test_figures_are_deterministic(tmp_path):
    v, t = bump_mesh()
    a = figures.deformation_figure((v, t), v[:, 2], tmp_path / "a")
    b = figures.deformation_figure((v, t), v[:, 2], tmp_path / "b")
    for x, y in zip(a, b):
        assert x.read_bytes() == y.read_bytes()


def test_mesh_drawing_covers_the_projection(tmp_path):
    # a square seen from the front: two triangles, axes limits around its extent
    import matplotlib.pyplot as plt

    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    t = np.array([[0, 1, 2], [0, 2, 3]])
    fig, ax = plt.subplots()
    drawn = figures.draw_mesh(ax, (v, t))
    assert isinstance(drawn, figures.GouraudMesh) and drawn.triangles.shape == (2, 3, 2)
    assert drawn.colours.shape == (2, 3, 4)
    flat = figures.draw_mesh(ax, (v, t), shading="flat")
    assert len(flat.get_paths()) == 2
    assert ax.get_xlim()[0] < 0 < 1 < ax.get_xlim()[1]
    plt.close(fig)
    with pytest.raises(ReportError, match="shading"):
        figures.draw_mesh(ax, (v, t), shading="phong")


def test_figure_bad_input(tmp_path):
    v, t = bump_mesh()
    with pytest.raises(ReportError, match="does not match"):
        figures.distance_matrix_figure(np.zeros((3, 3)), pd.DataFrame(
            {"scan_id": ["a"], "subject": ["s"], "expression": ["neutral"]}), tmp_path / "x")
    with pytest.raises(ReportError, match=r"\(K, N, 3\)"):
        figures.curves_figure((v, t), np.zeros((3, 4)), tmp_path / "x")
    with pytest.raises(ReportError, match="index out of range"):
        figures.surfaces_figure([(v, t + len(v))], tmp_path / "x")
    with pytest.raises(ReportError, match="values"):
        figures.deformation_figure((v, t), np.zeros(3), tmp_path / "x")


def test_sweep_figure(tmp_path):
    table = pd.DataFrame({"levels": [5, 10, 5, 10], "method": ["geodesic"] * 2 + ["icp"] * 2,
                          "rank1": [0.6, 0.8, 0.5, 0.5]})
    png, pdf = figures.sweep_figure(table, ["levels"], tmp_path / "sweep")
    assert png.read_bytes()[:8] == PNG_MAGIC
    with pytest.raises(ReportError, match="missing columns"):
        figures.sweep_figure(table, ["points"], tmp_path / "sweep")


def test_report_numbers_images_and_self_contained(run, tmp_path):
    tmp, _, figs = run
    summary = json.loads((tmp / "summary.json").read_text())
    config = {"dataset": {"kind": "synthetic", "subjects": 4, "seed": 7},
              "curves": {"levels": 10}}
    out = write_report(tmp_path / "report.html", summary, config, figs)
    text = out.read_text()
    # headline numbers, formatted as in the table, in summary order
    table = text[text.index('<table id="headline">'): text.index("</table>")]
    for name, metrics in summary.items():
        row = table[table.index(f'<td class="name">{name}</td>'):]
        row = row[: row.index("</tr>")]
        cells = re.findall(r"<td>([^<]*)</td>", row)
        assert cells[:3] == [f"{metrics['rank1']:.4f}", f"{metrics['eer']:.4f}",
                             f"{metrics['vr_at_far_0.001']:.4f}"]
        assert str(metrics["n_gallery"]) in cells and str(metrics["n_pairs"]) in cells
    assert text.index('id="results"') < text.index('id="figures"') < text.index('id="config"')
    assert "<details><summary>Config used" in text  # collapsed, at the end
    assert "kind: synthetic" in text and "levels: 10" in text
    # every figure embedded, byte for byte
    uris = re.findall(r'src="data:image/png;base64,([^"]+)"', text)
    assert len(uris) == len(figs)
    assert [base64.b64decode(u) for u in uris] == [p.read_bytes() for p in figs.values()]
    # no external references of any kind
    assert re.findall(r'(?:src|href)="(?!data:|#)', text) == []  # in-page anchors only
    assert "http://" not in text and "https://" not in text
    assert "<link" not in text and "<script" not in text
    assert not list(tmp_path.glob(".*"))


def test_report_errors(tmp_path):
    with pytest.raises(ReportError, match="no methods"):
        write_report(tmp_path / "r.html", {}, {})
    with pytest.raises(ReportError, match="does not exist"):
        write_report(tmp_path / "r.html", {"geodesic": {"rank1": 1.0}}, {},
                     [tmp_path / "missing.png"])
    assert not (tmp_path / "r.html").exists()
    heads, rows = headline_rows({"karcher": {"rank1": 0.5, "n_gallery": 3, "n_probes": 9}})
    assert heads == ["method", "rank-1", "EER", "gallery", "probes"]
    assert rows == [["karcher", "0.5000", "–", "3", "9"]]


# --------------------------------------------------------------------------- smooth surfaces


def sphere_mesh(n=10):
    """A coarse UV sphere of radius 40 mm (few triangles: flat shading shows facets)."""
    th, ph = np.meshgrid(np.linspace(0.15, np.pi - 0.15, n), np.linspace(0, 2 * np.pi, 2 * n,
                                                                          endpoint=False))
    v = 40 * np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1)
    v = v.reshape(-1, 3)
    idx = np.arange(2 * n * n).reshape(2 * n, n)
    nxt = np.roll(idx, -1, axis=0)
    a, b, c, d = idx[:, :-1], idx[:, 1:], nxt[:, :-1], nxt[:, 1:]
    t = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3),
                        np.stack([a, d, c], -1).reshape(-1, 3)])
    return v, t


def rendered(mesh, shading):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(3, 3), dpi=100)
    figures.draw_mesh(ax, mesh, shading=shading)
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(float)
    plt.close(fig)
    return img


def test_gouraud_shading_is_smoother_than_flat():
    # inside the silhouette, neighbouring pixels of a Gouraud-shaded sphere differ less than
    # those of a flat-shaded one (whose facets jump in brightness at every edge)
    v, t = sphere_mesh()
    out = {}
    for shading in ("flat", "gouraud"):
        img = rendered((v, t), shading).mean(axis=2)
        inside = img < 250
        inner = inside[1:-1, 1:-1] & inside[2:, 1:-1] & inside[:-2, 1:-1] & inside[1:-1, 2:] \
            & inside[1:-1, :-2]
        jumps = np.abs(img[2:, 1:-1] - img[1:-1, 1:-1]) + np.abs(img[1:-1, 2:] - img[1:-1, 1:-1])
        out[shading] = (np.percentile(jumps[inner], 99), inner.sum())
    assert out["gouraud"][1] > 1000 and out["flat"][1] > 1000  # both drew the sphere
    assert out["gouraud"][0] < 0.5 * out["flat"][0], out


def revolution_curves(k=8, n=24, a=0.01):
    """Closed curves r = lambda on the paraboloid z = -a r^2, and their levels."""
    lam = np.linspace(5.0, 40.0, k)
    s = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pts = np.stack([lam[:, None] * np.cos(s), lam[:, None] * np.sin(s),
                    -a * lam[:, None] ** 2 * np.ones_like(s)], -1)
    return pts, lam


def test_curve_surface_passes_through_the_curves_and_follows_the_surface():
    pts, lam = revolution_curves()
    k, n = pts.shape[:2]
    for refine in (1, 3):
        v, t = figures.curve_surface(pts, lam, refine=refine)
        assert v.shape == (1 + refine * k * refine * n, 3)
        assert t.shape == (refine * n * (1 + 2 * (refine * k - 1)), 3)
        assert t.min() == 0 and t.max() == len(v) - 1
        assert np.array_equal(v[0], [0, 0, 0])
        grid = v[1:].reshape(refine * k, refine * n, 3)
        np.testing.assert_allclose(grid[refine - 1::refine, ::refine], pts, atol=1e-12)
    # in between the curves (new rings and new samples) the points lie on the paraboloid
    r = np.hypot(v[:, 0], v[:, 1])
    assert np.abs(v[:, 2] + 0.01 * r ** 2).max() < 0.05                  # mm
    fine = v[1:].reshape(3 * k, 3 * n, 3)[2:]                             # beyond the first ring
    radius = np.hypot(fine[..., 0], fine[..., 1])
    assert np.abs(radius - radius.mean(axis=1, keepdims=True)).max() < 0.02 * radius.max()
    # normals of the triangles point out of the face (+z here), as face_mesh's do
    tri = v[t]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert (normal[:, 2] > 0).mean() > 0.99
    # a value per sample is interpolated with the points (a linear field stays linear)
    values = pts[..., 0] + 2.0
    v2, t2, vv = figures.curve_surface(pts, lam, refine=3, values=values, tip_value=2.0)
    np.testing.assert_array_equal(v2, v)
    assert np.abs(vv - (v2[:, 0] + 2.0)).max() < 1e-6 * 40
    with pytest.raises(ReportError, match="increasing"):
        figures.curve_surface(pts, lam[::-1])
    with pytest.raises(ReportError, match="values must have shape"):
        figures.curve_surface(pts, lam, values=np.zeros(3))
    with pytest.raises(ReportError, match=r"\(K, N >= 3, 3\)"):
        figures.curve_surface(np.zeros((3, 2, 3)))


def test_energy_plot_only_where_straightening_changed_something():
    assert figures.energy_changed([5.0, 3.0, 2.5])
    assert not figures.energy_changed([47.33, 47.33 - 1e-7])   # the 1e-7 axis of the issue
    assert not figures.energy_changed([3.0])
    assert not figures.energy_changed(None)
    assert not figures.energy_changed([0.0, 0.0])


# --------------------------------------------------------------------------- report sections


def test_read_benchmarks_credits_each_file_to_its_rule(tmp_path):
    bench = tmp_path / "benchmarks"
    head = "s\th:m:s\tmax_rss\tmax_vms\tmax_uss\tmax_pss\tio_in\tio_out\tmean_load\tcpu_time\n"
    files = {"preprocess/a.tsv": (3.0, 2.0, 100), "preprocess/b.tsv": (5.0, 4.0, 120),
             "preprocess/c.tsv": (10.0, 9.0, 90), "means/s01.tsv": (2.0, 1.0, 50),
             "means/_all.tsv": (1.0, 0.5, 60), "means/loo/a.tsv": (4.0, 3.0, 70),
             "recognition.tsv": (0.5, 0.2, 40), "other/x.tsv": (1.5, 1.0, 10)}
    for rel, (s, cpu, rss) in files.items():
        (bench / rel).parent.mkdir(parents=True, exist_ok=True)
        (bench / rel).write_text(head + f"{s}\t0:00:0{int(s)}\t{rss}\t0\t0\t0\t0\t0\t0\t{cpu}\n")
    (bench / "empty.tsv").write_text("")
    patterns = {"preprocess": "benchmarks/preprocess/{scan}.tsv",
                "mean_subject": "benchmarks/means/{subject}.tsv",
                "mean_loo": "benchmarks/means/loo/{scan}.tsv",
                "mean_all": "benchmarks/means/_all.tsv", "recognition": "benchmarks/recognition.tsv"}
    jobs = report.read_benchmarks(bench, patterns)
    rule = dict(zip(jobs["job"], jobs["rule"]))
    assert rule == {"means/_all.tsv": "mean_all", "means/loo/a.tsv": "mean_loo",
                    "means/s01.tsv": "mean_subject", "other/x.tsv": "other",
                    "preprocess/a.tsv": "preprocess", "preprocess/b.tsv": "preprocess",
                    "preprocess/c.tsv": "preprocess", "recognition.tsv": "recognition"}
    table = report.timing_table(jobs).set_index("rule")
    assert table.index[0] == "preprocess"                    # largest total first
    assert table.loc["preprocess", "jobs"] == 3
    assert table.loc["preprocess", "total_s"] == 18.0
    assert table.loc["preprocess", "median_s"] == 5.0
    assert table.loc["preprocess", "cpu_s"] == 15.0
    assert table.loc["preprocess", "max_rss_mb"] == 120
    assert np.isclose(table["share"].sum(), 1.0)
    assert report.read_benchmarks(tmp_path / "none") is None


def test_read_rejected_and_levels_table(tmp_path):
    from types import SimpleNamespace

    assert report.read_rejected(tmp_path / "rejected.csv") is None
    (tmp_path / "rejected.csv").write_text("scan_id,step,reason\ns9,preprocess,no nose <found>\n")
    table = report.read_rejected(tmp_path / "rejected.csv")
    assert table.to_dict("records") == [{"scan_id": "s9", "step": "preprocess",
                                         "reason": "no nose <found>"}]
    (tmp_path / "bad.csv").write_text("scan,why\ns9,x\n")
    with pytest.raises(ReportError, match=r"bad.csv: missing columns \['scan_id', 'step'"):
        report.read_rejected(tmp_path / "bad.csv")
    (tmp_path / "empty.csv").write_text("")
    assert report.read_rejected(tmp_path / "empty.csv").empty
    lv = np.array([10.0, 20.0, 30.0])
    old = [SimpleNamespace(levels=lv, attrs={"scan_id": "a"})]
    assert report.levels_table(old) is None                   # no masks: older runs
    faces = old + [SimpleNamespace(levels=lv, valid=np.array([True, True, False]),
                                   attrs={"scan_id": "b"})]
    lt = report.levels_table(faces)
    assert lt.to_dict("records") == [
        {"scan_id": "a", "levels_used": 3, "levels_total": 3, "missing": ""},
        {"scan_id": "b", "levels_used": 2, "levels_total": 3, "missing": "30"}]


def test_expression_table_from_summary_or_from_ranks():
    scans = pd.DataFrame({"scan_id": ["a_n", "a_s", "b_n", "b_s", "a_f", "b_f"],
                          "subject": list("aabbab"),
                          "expression": ["neutral", "smile", "neutral", "smile", "frown",
                                         "frown"]})
    ranks = pd.DataFrame({"method": ["icp"] * 4, "scan_id": ["a_s", "b_s", "a_f", "b_f"],
                          "rank": [1, 2, 1, 1]})
    summary = {"icp": {"rank1": 0.75},
               "paper": {"rank1": 0.5, "rank1_by_expression": {"smile": 1.0, "frown": 0.0}},
               "provenance": {"config_sha256": "x"}}
    t = report.expression_table(summary, ranks, scans)
    got = {(r.method, r.expression): (r.rank1, r.n_probes) for r in t.itertuples()}
    assert got[("icp", "smile")] == (0.5, 2) and got[("icp", "frown")] == (1.0, 2)
    assert got[("paper", "smile")][0] == 1.0 and pd.isna(got[("paper", "smile")][1])
    assert "provenance" not in set(t["method"])
    assert report.expression_table({"icp": {"rank1": 1.0}}) is None
    # counts from ranks.csv beside the summary's rates
    both = report.expression_table({"icp": {"rank1": 0.75, "rank1_by_expression":
                                            {"smile": 0.5, "frown": 1.0}}}, ranks, scans)
    assert both["n_probes"].tolist() == [2, 2]
    with pytest.raises(ReportError, match="'zz' is not in the scan table"):
        report.expression_table(summary, ranks.assign(scan_id="zz"), scans)


def test_report_sections_when_present_and_when_absent(run, tmp_path):
    tmp, summary, figs = run
    by_expr = pd.DataFrame({"method": ["geodesic", "geodesic", "icp", "icp"],
                            "expression": ["smile", "frown"] * 2, "rank1": [0.5, 1.0, 1.0, 1.0],
                            "n_probes": [2, 2, 2, 2]})
    rejected = pd.DataFrame({"scan_id": ["s05_smile"], "step": ["curves"],
                             "reason": ["level 40 mm reaches the rim <x>"]})
    levels = pd.DataFrame({"scan_id": ["s01_neutral", "s02_smile"], "levels_used": [3, 2],
                           "levels_total": [3, 3], "missing": ["", "30"]})
    timings = pd.DataFrame({"rule": ["preprocess", "preprocess", "report"],
                            "job": ["p/a", "p/b", "r"], "s": [3.0, 5.0, 1.0],
                            "cpu_time": [2.0, 4.0, 1.0], "max_rss": [100.0, 120.0, 50.0]})
    record = {"facegeo_version": "0.1.0", "git": {"commit": "a" * 40, "dirty": False},
              "python": "3.11.7", "packages": {"numpy": "2.4.6"}, "config_sha256": "c" * 64,
              "n_inputs": 12, "inputs_sha256": "d" * 64}
    text = report.render_report({**summary, "provenance": record}, {"curves": {"levels": 3}},
                                figs, by_expression=by_expr, rejected=rejected, levels=levels,
                                timings=timings, inputs_table="inputs_sha256.csv",
                                run={"scans": 12, "subjects": 4})
    order = [text.index(f'id="{i}"') for i in ("results", "by-expression", "figures", "failed",
                                               "cost", "provenance", "config")]
    assert order == sorted(order)
    assert '<td class="name">provenance</td>' not in text     # not a method row
    assert "0.500 <span class=\"note\">(1/2)</span>" in text
    assert "Hardest expression" in text and "<b>smile</b>" in text
    assert "1</b> scan(s) of 12 rejected (curves: 1)" in text
    assert "reaches the rim &lt;x&gt;" in text                  # escaped
    assert "1 of 2 scans use all 3 levels" in text and "2 / 3" in text
    assert "3 jobs took 9 s" in text and "<b>preprocess</b> (89%" in text
    assert "a" * 40 in text and "c" * 64 in text and "inputs_sha256.csv" in text
    assert "commit aaaaaaaaaaaa" in text                       # in the subtitle too
    # without the optional inputs: the sections say so instead of failing
    # every value of the provenance record is escaped, the input count included
    hostile = {**record, "n_inputs": "<img src=x onerror=alert(1)>"}
    text = report.render_report({**summary, "provenance": hostile}, {})
    assert "<img" not in text and "&lt;img src=x onerror=alert(1)&gt;; digest" in text
    bare = report.render_report(summary, {})
    assert "records no rejections" in bare and "no per-level mask" in bare
    assert 'id="cost"' not in bare and 'id="provenance"' not in bare
    assert "<script" not in bare


def test_curve_surface_leaves_out_invalid_levels():
    pts, lam = revolution_curves()
    valid = np.ones(len(lam), dtype=bool)
    valid[[2, 5]] = False
    v, t = figures.curve_surface(pts, lam, refine=2, valid=valid)
    w, u = figures.curve_surface(pts[valid], lam[valid], refine=2)
    np.testing.assert_array_equal(v, w)
    np.testing.assert_array_equal(t, u)
    with pytest.raises(ReportError, match="at least one True"):
        figures.curve_surface(pts, lam, valid=np.zeros(len(lam), bool))


def test_read_levels(tmp_path):
    assert report.read_levels(tmp_path / "levels.csv") is None
    (tmp_path / "levels.csv").write_text(
        "scan_id,n_levels,valid_levels,max_level_mm,valid_up_to_mm,missing_reason\n"
        "a,3,3,30.0,30.0,\n"
        "b,3,2,30.0,20.0,level 3 (30.000 mm) and beyond: reaches the rim\n")
    lt = report.read_levels(tmp_path / "levels.csv")
    assert lt.to_dict("records") == [
        {"scan_id": "a", "levels_used": 3, "levels_total": 3, "missing": ""},
        {"scan_id": "b", "levels_used": 2, "levels_total": 3,
         "missing": "level 3 (30.000 mm) and beyond: reaches the rim"}]
    (tmp_path / "bad.csv").write_text("scan_id,n_levels\na,3\n")
    with pytest.raises(ReportError, match=r"bad.csv: missing columns \['valid_levels'\]"):
        report.read_levels(tmp_path / "bad.csv")


def test_headline_rejection_columns_and_vr_column_by_exact_key():
    heads, rows = headline_rows({"icp": {"rank1": 0.9, "eer": 0.1, "vr_at_far_0.001": 0.8,
                                         "vr_at_far_0.001_rejected_as_misses": 0.7,
                                         "failure_to_acquire": 0.05,
                                         "rank1_rejected_as_misses": 0.85}})
    assert heads == ["method", "rank-1", "EER", "VR at FAR 0.001", "FTA", "rank-1 (FTA = miss)"]
    assert rows == [["icp", "0.9000", "0.1000", "0.8000", "0.0500", "0.8500"]]


def test_face_surface_is_the_curve_surface_of_the_valid_levels():
    from types import SimpleNamespace

    pts, lam = revolution_curves()
    valid = np.ones(len(lam), dtype=bool)
    valid[3] = False
    face = SimpleNamespace(levels=lam, valid=valid, curve_points=lambda: pts)
    v, t = figures.face_surface(face, refine=2)
    w, u = figures.curve_surface(pts[valid], lam[valid], refine=2)
    np.testing.assert_array_equal(v, w)
    np.testing.assert_array_equal(t, u)
    # a face without a mask: every level
    v, t = figures.face_surface(SimpleNamespace(levels=lam, curve_points=lambda: pts))
    assert len(v) == len(figures.curve_surface(pts, lam)[0])


def test_note_figure_says_why_in_png_and_pdf(tmp_path):
    png, pdf = figures.note_figure("No person has two accepted scans.", tmp_path / "g.png",
                                   title="same person")
    assert png.read_bytes()[:8] == PNG_MAGIC and pdf.read_bytes()[:5] == b"%PDF-"
    again = figures.note_figure("No person has two accepted scans.", tmp_path / "h",
                                title="same person")
    assert again[0].read_bytes() == png.read_bytes()      # deterministic
    other = figures.note_figure("Something else.", tmp_path / "k", title="same person")
    assert other[0].read_bytes() != png.read_bytes()


def test_read_caption_fills_wildcards_and_refuses_other_markup(tmp_path):
    p = tmp_path / "c.rst"
    p.write_text("Distance matrix ({{ snakemake.wildcards.method }}):\n  dark is near.\n")
    assert report.read_caption(p, {"method": "icp"}) == "Distance matrix (icp): dark is near."
    with pytest.raises(ReportError, match="wildcard 'method'"):
        report.read_caption(p)
    p.write_text("{% if x %}a{% endif %}")
    with pytest.raises(ReportError, match="template markup"):
        report.read_caption(p)
    with pytest.raises(ReportError, match="cannot read"):
        report.read_caption(tmp_path / "missing.rst")


def test_every_figure_has_one_caption_file_that_both_reports_read():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    rules = "\n".join(p.read_text() for p in sorted((root / "workflow" / "rules").glob("*.smk")))
    pairs = re.findall(
        r'"\{rr\}/figures/([\w{}]+)\.png",\s*caption="\.\./report/(\w+)\.rst"', rules)
    named = {fig: cap for fig, cap in pairs}
    assert len(named) == len(pairs) == 14
    # the methods under the elastic metric share one rule (a wildcard over them), so Snakemake's
    # report gives them one caption; the HTML report reads each method's own
    methods = re.search(r'radial_method="([\w|]+)"', rules).group(1).split("|")
    assert methods == ["radial", "radial_fitted", "elastic"]
    assert named.pop("distance_matrix_{radial_method}") == "distance_matrix_elastic_metric"
    for fig in ["distance_matrix_elastic_metric"] + [f"distance_matrix_{m}" for m in methods]:
        assert len(report.read_caption(root / "workflow" / "report" / f"{fig}.rst")) > 40
    for fig, cap in named.items():
        # one text per figure, named after it (each distance matrix its own)
        assert cap == fig
        text = report.read_caption(root / "workflow" / "report" / f"{cap}.rst")
        assert len(text) > 40
    common = (root / "workflow" / "rules" / "common.smk").read_text()
    listed = re.search(r"FIGURES = \(([^)]*)\)", common).group(1)
    assert set(re.findall(r'"(\w+)"', listed)) | {"metric_weights"} == \
        {c for c in named.values() if not c.startswith("distance_matrix_")}
    assert {c for c in named.values() if c.startswith("distance_matrix_")} == {
        f"distance_matrix_{m}" for m in ("paper", "fitted", "icp")}


def test_report_rank1_by_yaw_bin_and_mouth_when_summary_has_them():
    groups = {"by_yaw": {"0-10": {"n_scans": 4, "n_rejected": 0, "failure_to_acquire": 0.0,
                                  "n_probes": 2, "rank1": 1.0, "rank1_rejected_as_misses": 1.0},
                         "20-30": {"n_scans": 4, "n_rejected": 1, "failure_to_acquire": 0.25,
                                   "n_probes": 3, "rank1": 0.5,
                                   "rank1_rejected_as_misses": 1 / 3}},
              "by_mouth": {"open": {"n_scans": 2, "n_rejected": 0, "failure_to_acquire": 0.0,
                                    "n_probes": 2, "rank1": 0.5,
                                    "rank1_rejected_as_misses": 0.5}}}
    summary = {"paper": {"rank1": 0.8, "eer": 0.1, **groups},
               "icp": {"rank1": 0.9, "eer": 0.05, "by_yaw": {
                   "20-30": {**groups["by_yaw"]["20-30"], "rank1": 1.0,
                             "rank1_rejected_as_misses": 2 / 3}}}}
    text = report.render_report(summary, {})
    yaw = text[text.index('id="by-yaw"'):text.index("</table>", text.index('id="by-yaw"'))]
    assert "<th>yaw</th><th>probes</th><th>FTA</th><th>paper</th><th>icp</th>" in yaw
    assert '0.500 <span class="note">(0.333)</span>' in yaw         # paper, 20-30
    assert '1.000 <span class="note">(0.667)</span>' in yaw         # icp, 20-30
    assert "<td>–</td>" in yaw or ">–<" in yaw                       # icp has no 0-10 bin
    assert "0.250" in yaw                                             # the bin's FTA
    assert 'id="by-mouth"' in text and "Rank-1 by mouth" in text
    bare = report.render_report({"paper": {"rank1": 0.8, "eer": 0.1}}, {})
    assert 'id="by-yaw"' not in bare and 'id="by-mouth"' not in bare
