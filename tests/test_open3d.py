"""facegeo.core._open3d: open3d imported without its plotly viewer, which stays loadable."""

import subprocess
import sys

import pytest


def run(code: str) -> str:
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    return r.stdout


def test_open3d_loads_without_dash_and_works():
    out = run(
        "import sys\n"
        "from facegeo.core._open3d import open3d\n"
        "o3d = open3d()\n"
        "mesh = o3d.geometry.TriangleMesh.create_sphere(radius=2.0)\n"
        "print(len(mesh.vertices) > 0, 'dash' in sys.modules,\n"
        "      'open3d.visualization.draw_plotly' in sys.modules)\n"
        "try:\n"
        "    o3d.visualization.draw_plotly([mesh])\n"
        "except RuntimeError as e:\n"
        "    print(e)\n")
    first, message = out.splitlines()
    assert first == "True False False"
    assert "import open3d.visualization.draw_plotly" in message


def test_the_real_viewer_loads_when_imported():
    pytest.importorskip("dash")
    out = run(
        "from facegeo.core._open3d import open3d\n"
        "open3d()\n"
        "import open3d.visualization.draw_plotly as viewer\n"
        "print(type(viewer).__name__, callable(viewer.get_plotly_fig), hasattr(viewer, 'go'))\n")
    assert out.split() == ["module", "True", "True"]
