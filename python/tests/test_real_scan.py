"""A real scan from ../shared/data (or $LHVIS_DATA_DIR): headsq, a quarter-resolution head CT with
signed 16-bit voxels and anisotropic spacing, read from a detached NRRD header over a raw file,
analysed, clustered and rendered as the command line does. Skipped when the data is absent."""
import json

import numpy as np
import pytest

import lhvis
from conftest import data_dir, read_png, run_cli

DATA = data_dir()
pytestmark = pytest.mark.skipif(DATA is None or not (DATA / "headsq").is_dir(),
                                reason="no real scans: ../shared/data/headsq not found (set LHVIS_DATA_DIR)")


@pytest.fixture(scope="module")
def scan():
    return DATA / "headsq" / "headsq_64x64x93_int16.nhdr"


def test_headsq_like_the_command_line(scan, tmp_path):
    v = lhvis.read(scan)
    assert v.shape == (93, 64, 64) and v.dtype == "int16"
    assert v.spacing == pytest.approx((3.2, 3.2, 1.5))
    raw = np.fromfile(DATA / "headsq" / "headsq_64x64x93_int16.raw", dtype="<i2").reshape(93, 64, 64)
    assert np.array_equal(v.array, raw)

    run_cli("analyze", scan, "-o", tmp_path, "--no-cache", "-q", "--outputs", "classification")
    c = lhvis.analyze(v).cluster()
    expected = json.loads((tmp_path / "clusters.json").read_text())
    assert c.to_dict() == expected and len(c.clusters) >= 2
    assert np.array_equal(c.labels, lhvis.read(tmp_path / "labels.nrrd").array)

    out = tmp_path / "headsq.png"
    run_cli("render", scan, "--tf", "auto", "--size", "48x64", "--elevation", "10", "--no-cache", "-q", "-o", out)
    assert np.array_equal(lhvis.render(c, width=48, height=64, elevation=10), read_png(out))


def test_headsq_thin_layer_hint_parts_the_skin(scan):
    """The hint lhvis analyze applies (the skin between air and bone): left a hint with
    thin_layer_hints=False, applied by default, as the thin layer given by hand."""
    v = lhvis.read(scan)
    c = lhvis.analyze(v, thin_layer_hints=False).cluster()
    hints = c.thin_layer_hints()
    assert len(hints) == 1
    h = hints[0]
    assert h["name"] == c.clusters[h["cluster"]]["name"]
    assert h["value"] == pytest.approx(1106, abs=30) and h["low"] == pytest.approx(176, abs=30)
    assert h["width_mm"] > 1.6 * h["sides_width_mm"]
    assert "--thin-layer" in h["note"]
    parted = lhvis.analyze(v, thin_layers=[(h["value"], h["low"], h["high"])]).cluster()
    assert h["name"] not in [k["name"] for k in parted.clusters]  # the air|bone cluster is gone
    assert parted.thin_layer_hints() == []
    # By default analyze applies it: the same clusters, and a note of what it did.
    a = lhvis.analyze(v)
    assert len(a.thin_layer_hints_applied) == 1 and "--thin-layer 1106:176:2164" in a.thin_layer_hints_applied[0]
    assert "thin_layers=1106:176:2164" in a.parameters
    assert [k["name"] for k in a.cluster().clusters] == [k["name"] for k in lhvis.analyze(v, thin_layers=["1106:176:2164"]).cluster().clusters]
    assert lhvis.analyze(v, method="thesis").thin_layer_hints_applied == []
