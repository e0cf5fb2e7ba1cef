"""Figures (PNG + PDF, deterministic) and the self-contained HTML report."""

import base64
import json
import re

import numpy as np
import pandas as pd
import pytest

from facegeo import figures
from facegeo.errors import ReportError
from facegeo.recognition import evaluate
from facegeo.report import headline_rows, write_report

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def grid_mesh(n=12, bump=10.0):
    x, y = np.meshgrid(np.linspace(-50, 50, n), np.linspace(-60, 60, n))
    z = bump * np.exp(-(x ** 2 + y ** 2) / 800)
    v = np.stack([x.ravel(), y.ravel(), z.ravel()], 1)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    t = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3),
                        np.stack([a, d, c], -1).reshape(-1, 3)])
    return v, t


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
    v, t = grid_mesh()
    pts = np.stack([np.stack([r * np.cos(s), 1.2 * r * np.sin(s), np.full_like(s, 5.0)], 1)
                    for r in (10, 20, 30)
                    for s in [np.linspace(0, 2 * np.pi, 40, endpoint=False)]])
    figs = {
        "distance matrix": figures.distance_matrix_figure(mats["geodesic"], scans, tmp / "dm")[0],
        "CMC": figures.cmc_figure(cmcs, tmp / "cmc.png")[0],
        "ROC": figures.roc_figure(rocs, tmp / "roc",
                                  eers={k: s["eer"] for k, s in summary.items()})[0],
        "path": figures.surfaces_figure([(v, t), grid_mesh(bump=15)], tmp / "path",
                                        energy=[5, 3, 2.5, 2.4], titles=["t=0", "t=1"])[0],
        "deformation": figures.deformation_figure((v, t), np.linalg.norm(v, axis=1),
                                                  tmp / "deform")[0],
        "means": figures.means_figure([(v, t)] * 2, grid_mesh(bump=12), tmp / "means")[0],
        "curves": figures.curves_figure((v, t), pts, tmp / "curves")[0],
        "preprocess": figures.preprocess_figure((v, t), grid_mesh(n=8), tmp / "pre")[0],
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
    v, t = grid_mesh()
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
    coll = figures.draw_mesh(ax, (v, t))
    assert len(coll.get_paths()) == 2
    assert ax.get_xlim()[0] < 0 < 1 < ax.get_xlim()[1]
    plt.close(fig)


def test_figure_bad_input(tmp_path):
    v, t = grid_mesh()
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
    assert text.index("Headline numbers") < text.index("Config used") < text.index("Figures")
    assert "kind: synthetic" in text and "levels: 10" in text
    # every figure embedded, byte for byte
    uris = re.findall(r'src="data:image/png;base64,([^"]+)"', text)
    assert len(uris) == len(figs)
    assert [base64.b64decode(u) for u in uris] == [p.read_bytes() for p in figs.values()]
    # no external references of any kind
    assert re.findall(r'(?:src|href)="(?!data:)', text) == []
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
