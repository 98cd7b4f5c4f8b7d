"""lhvis.render and lhvis.TransferFunction against `lhvis render`: the same pixels (PNG files decoded
with zlib by the tests' own reader), for the automatic LH function, a file and a function object."""
import numpy as np
import pytest

import lhvis
from conftest import cli_error, read_png, run_cli


def cli_render(phantom_file, work, *flags):
    out = work / "cli_render.png"
    run_cli("render", phantom_file, "-o", out, "--no-cache", "-q", *flags)
    return read_png(out)


def test_auto_equals_lhvis_render_tf_auto(volume, analysis, phantom_file, work):
    expected = cli_render(phantom_file, work, "--tf", "auto", "--size", "64x48", "--azimuth", "30", "--elevation", "20")
    img = lhvis.render(volume, "auto", width=64, height=48, azimuth=30, elevation=20)
    assert img.shape == (48, 64, 4) and img.dtype == np.uint8
    assert img.flags.owndata is False and img.flags.writeable  # the array owns the frame through its capsule
    assert np.array_equal(img, expected)
    assert img[..., 3].max() > 0  # something was drawn
    # The same frame from an Analysis and from its Classification (no new trace).
    assert np.array_equal(lhvis.render(analysis, width=64, height=48, azimuth=30, elevation=20), expected)
    c = analysis.cluster()
    assert np.array_equal(lhvis.render(c, "auto", width=64, height=48, azimuth=30, elevation=20), expected)


def test_classification_options_reach_the_automatic_function(volume, analysis, phantom_file, work):
    expected = cli_render(phantom_file, work, "--tf", "auto", "--size", "40x40", "--bandwidth", "0.3", "--ortho",
                          "--background", "white", "--lh-step", "0.5")
    assert np.array_equal(lhvis.render(volume, "auto", width=40, height=40, bandwidth=0.3, ortho=True,
                                       background="white", lh_step=0.5), expected)
    expected = cli_render(phantom_file, work, "--tf", "auto", "--size", "40x40", "--bandwidth", "0.3")
    assert np.array_equal(lhvis.render(analysis, "auto", width=40, height=40, bandwidth=0.3), expected)
    assert np.array_equal(lhvis.render(analysis.cluster(bandwidth=0.3), width=40, height=40), expected)


def test_a_file_and_a_function_object(volume, analysis_dir, phantom_file, work):
    tf_path = analysis_dir / "tf.json"
    expected = cli_render(phantom_file, work, "--tf", tf_path, "--size", "48x48", "--mode", "btf", "--no-shading")
    assert np.array_equal(lhvis.render(volume, tf_path, width=48, height=48, mode="btf", no_shading=True), expected)
    tf = lhvis.TransferFunction.load(tf_path)
    assert tf.kind == "lh"
    assert np.array_equal(lhvis.render(volume, tf, width=48, height=48, mode="btf", no_shading=True), expected)
    # A classification's automatic function is tf.json's.
    assert lhvis.analyze(volume).cluster().transfer_function().to_json() == tf.to_json()


def test_a_1d_function_from_points(volume, phantom_file, work):
    tf = lhvis.TransferFunction.intensity([(0, 0, 0, 0, 0), (90, 1, 0.5, 0.2, 0.05), (200, 1, 1, 1, 0.8)], name="ramp")
    assert tf.kind == "1d"
    path = work / "ramp.json"
    tf.save(path)
    assert lhvis.TransferFunction.load(path).to_json() == tf.to_json()
    for flags, kwargs in [(["--mode", "mip"], dict(mode="mip")),
                          (["--gradient", "on-the-fly", "--azimuth", "-45", "--zoom", "1.5"],
                           dict(gradient="on-the-fly", azimuth=-45, zoom=1.5)),
                          (["--background", "0.2,0.3,0.4", "--light", "1,0,1", "--step", "0.25"],
                           dict(background=(0.2, 0.3, 0.4), light=(1, 0, 1), step=0.25))]:
        expected = cli_render(phantom_file, work, "--tf", path, "--size", "32x24", *flags)
        assert np.array_equal(lhvis.render(volume, tf, width=32, height=24, **kwargs), expected), flags


def test_render_errors(volume, phantom_file, work):
    out = work / "x.png"
    with pytest.raises(ValueError) as e:
        lhvis.render(volume, width=0, height=10)
    assert str(e.value) == cli_error("render", phantom_file, "--tf", "auto", "--size", "0x10", "-o", out).replace("--size", "width/height")
    with pytest.raises(ValueError) as e:
        lhvis.render(volume, zoom=0)
    assert str(e.value) == cli_error("render", phantom_file, "--tf", "auto", "--zoom", "0", "-o", out).replace("--zoom", "zoom")
    missing = work / "missing_tf.json"
    with pytest.raises(FileNotFoundError) as e:
        lhvis.render(volume, missing)
    assert str(e.value) == cli_error("render", phantom_file, "--tf", missing, "-o", out)
    with pytest.raises(ValueError, match="mode xray: unknown mode"):
        lhvis.render(volume, mode="xray")
    with pytest.raises(ValueError, match="points: "):
        lhvis.TransferFunction.intensity([(10, 0, 0, 0, 0), (5, 1, 1, 1, 2)])
    with pytest.raises(TypeError, match="expected a Volume, an Analysis or a Classification"):
        lhvis.render(np.zeros((4, 4, 4), np.uint8))
    with pytest.raises(TypeError, match="unexpected keyword argument 'sigma'"):
        lhvis.render(lhvis.analyze(volume), sigma=2)  # an Analysis has its analysis options already


def test_write_png_round_trip(work):
    img = (np.arange(5 * 7 * 4) % 256).astype(np.uint8).reshape(5, 7, 4)
    lhvis.write_png(work / "p.png", img)
    assert np.array_equal(read_png(work / "p.png"), img)
    gray = np.arange(12, dtype=np.uint8).reshape(3, 4)
    lhvis.write_png(work / "g.png", gray)
    assert np.array_equal(read_png(work / "g.png")[..., 0], gray)
