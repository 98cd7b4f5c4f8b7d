"""lhvis.analyze, Analysis.cluster, classify_voxel and lhvis.trace against `lhvis analyze` and
`lhvis trace` on a phantom: identical arrays, the same clusters.json, the same errors."""
import gc
import json
import sys

import numpy as np
import pytest

import lhvis
from conftest import cli_error, read_nrrd, run_cli


def test_arrays_equal_the_analysis_folder(analysis, analysis_dir):
    _, lh = read_nrrd(analysis_dir / "lh.nrrd")  # (z, y, x, 2)
    assert analysis.lh.shape == (2, 40, 40, 40) and analysis.lh.dtype == np.float32
    assert np.array_equal(analysis.lh[0], lh[..., 0]) and np.array_equal(analysis.lh[1], lh[..., 1])
    gm = lhvis.read(analysis_dir / "gradient_magnitude.nrrd").array
    assert analysis.gradient_magnitude.dtype == np.float32
    assert np.array_equal(analysis.gradient_magnitude, gm)
    g = analysis.gradient  # (z, y, x, 3): |g| is the float sum of these squares, rounded once more
    assert g.shape == (40, 40, 40, 3)
    # Both view the packed texels (gx, gy, gz, |g|): |g| starts three floats after gx.
    address = lambda a: a.__array_interface__["data"][0]  # noqa: E731
    assert address(analysis.gradient_magnitude) == address(g) + 12
    assert np.may_share_memory(g, analysis.gradient_magnitude)
    assert np.allclose(np.linalg.norm(g.astype(np.float64), axis=-1), gm, rtol=1e-6, atol=1e-6)
    header, h = read_nrrd(analysis_dir / "lh_histogram.nrrd")
    assert np.array_equal(analysis.histogram, h)  # [H, L]: F_L fastest in the file
    lo, hi = analysis.histogram_range
    step = (hi - lo) / (h.shape[0] - 1)
    assert header["axis mins"].split()[0] == f"{lo - step / 2:g}"
    _, hm = read_nrrd(analysis_dir / "lh_histogram_mirrored.nrrd")
    assert np.array_equal(analysis.mirrored_histogram, hm)
    assert analysis.histogram.sum() == 40 ** 3


def test_arrays_are_views_that_outlive_the_analysis(volume):
    a = lhvis.analyze(volume)
    lh, gm, hist = a.lh, a.gradient_magnitude, a.histogram
    for arr in (lh, gm, hist):
        assert not arr.flags.owndata and not arr.flags.writeable
    assert np.shares_memory(a.lh, lh) and np.shares_memory(a.gradient_magnitude, gm)
    assert gm.strides == (16 * 40 * 40, 16 * 40, 16)  # |g| straight out of the packed gradient texels
    saved = lh.copy(), gm.copy(), hist.copy()
    refs = sys.getrefcount(a)
    c = a.cluster()
    labels = c.labels
    assert sys.getrefcount(a) == refs  # arrays and classifications hold the C++ objects, not the Python one
    labels_copy = labels.copy()
    del a, c
    gc.collect()
    assert np.array_equal(lh, saved[0]) and np.array_equal(gm, saved[1]) and np.array_equal(hist, saved[2])
    assert np.array_equal(labels, labels_copy)


def test_clusters_labels_and_bins_equal_the_folder(analysis, analysis_dir):
    c = analysis.cluster()
    expected = json.loads((analysis_dir / "clusters.json").read_text())
    assert c.to_dict() == expected
    assert c.clusters == expected["clusters"] and c.label_info == expected["labels"]
    labels = lhvis.read(analysis_dir / "labels.nrrd").array
    assert c.labels.dtype == np.uint16 and np.array_equal(c.labels, labels)
    # bin_cluster: the cluster of each clustered bin; every cluster's mode bin lies in its cluster.
    bins = c.bin_cluster
    assert bins.shape == c.histogram.shape == (expected["histogram"]["bins"],) * 2
    assert set(np.unique(bins)) <= {-1} | {k["id"] for k in expected["clusters"]}
    assert np.all((bins >= 0) == (c.histogram > 0))
    for k in expected["clusters"]:
        assert np.count_nonzero(bins == k["id"]) == k["bins"]


def test_options_mirror_the_command_line_flags(volume, phantom_file, work):
    d = work / "analysis_options"
    run_cli("analyze", phantom_file, "-o", d, "--no-cache", "-q", "--derivative", "central", "--integrator", "rk2",
            "--lh-bins", "64", "--bandwidth", "0.15", "--kernel", "normal", "--mirrored", "--histogram-size", "32")
    a = lhvis.analyze(volume, derivative="central", integrator="rk2", lh_bins=64)
    c = a.cluster(bandwidth=0.15, kernel="normal", mirrored=True, histogram_size=32)
    _, lh = read_nrrd(d / "lh.nrrd")
    assert np.array_equal(a.lh[0], lh[..., 0]) and np.array_equal(a.lh[1], lh[..., 1])
    assert c.to_dict() == json.loads((d / "clusters.json").read_text())
    assert np.array_equal(c.labels, lhvis.read(d / "labels.nrrd").array)
    # Re-clustering reuses the LH values: the same arrays, no new trace.
    lh_before = a.lh
    c2 = a.cluster(bandwidth=0.3)
    assert np.shares_memory(a.lh, lh_before) and a.lh_source == "computed"
    assert c2.to_dict()["parameters"]["bandwidth"] == 0.3


def test_write_folder_writes_what_the_command_line_writes(analysis, analysis_dir, work):
    d = work / "from_python"
    analysis.write_folder(d)
    for name in ("lh.nrrd", "gradient_magnitude.nrrd", "labels.nrrd", "clusters.json", "tf.json", "lh_histogram.nrrd"):
        assert (d / name).read_bytes() == (analysis_dir / name).read_bytes(), name


def test_second_derivative_and_threads(volume, analysis):
    d2 = analysis.second_derivative
    assert d2.shape == (40, 40, 40) and d2.dtype == np.float32 and not d2.flags.writeable
    for voxel in ((12, 20, 20), (28, 20, 20), (20, 9, 20)):
        assert lhvis.trace(volume, *voxel)["second_derivative"] == d2[voxel[2], voxel[1], voxel[0]]
    # The mirrored pair swaps L and H where f'' > 0 (thesis 4.4.2): the histogram's total is the same.
    assert analysis.mirrored_histogram.sum() == analysis.histogram.sum()
    # Results are identical for any thread count.
    try:
        lhvis.set_threads(1)
        assert lhvis.threads() == 1
        one = lhvis.analyze(volume)
    finally:
        lhvis.set_threads(0)
    assert np.array_equal(one.lh, analysis.lh) and np.array_equal(one.histogram, analysis.histogram)
    with pytest.raises(ValueError, match=r"threads: -1 is outside 0..1024 threads"):
        lhvis.set_threads(-1)


def test_classify_voxel_agrees_with_the_labels(analysis):
    c = analysis.cluster()
    rng = np.random.default_rng(7)
    for x, y, z in rng.integers(0, 40, size=(12, 3)):
        r = c.classify_voxel(int(x), int(y), int(z))
        assert r["voxel"] == (x, y, z)
        assert r["cluster"] + 1 == c.labels[z, y, x]  # label = cluster id + 1 without the connected split
        assert r["low"] == analysis.lh[0, z, y, x] and r["high"] == analysis.lh[1, z, y, x]
        assert r == analysis.classify_voxel(int(x), int(y), int(z))
    centre = c.classify_voxel(20, 20, 20)
    assert centre["kind"] == "material" and centre["name"] == c.clusters[centre["cluster"]]["name"]


def test_trace_equals_lhvis_trace_json(volume, phantom_file, work):
    for voxel in ((12, 20, 20), (20, 20, 20), (5, 31, 17)):
        r = run_cli("trace", phantom_file, *voxel, "--json", "--no-cache", "-q", "-o", work / "trace.png")
        expected = json.loads(r.stdout)
        del expected["plot"]
        got = lhvis.trace(volume, *voxel)
        assert json.loads(json.dumps(got)) == expected
        assert lhvis.analyze(volume).trace(*voxel) == got
    r = run_cli("trace", phantom_file, "12", "20", "20", "--json", "--no-cache", "-q", "--step", "0.5", "-o", work / "t.png")
    assert json.loads(json.dumps(lhvis.trace(volume, 12, 20, 20, step=0.5)))["high_path"] == json.loads(r.stdout)["high_path"]


def test_option_errors_name_the_keyword_with_the_command_lines_message(volume, analysis, phantom_file, work):
    out = work / "err"
    cases = [({"sigma": 0}, ["--sigma", "0"]), ({"step": 1000}, ["--step", "1000"]),
             ({"lh_bins": 3}, ["--lh-bins", "3"]), ({"max_length": -1}, ["--max-length", "-1"])]
    for kwargs, flags in cases:
        with pytest.raises(ValueError) as e:
            lhvis.analyze(volume, **kwargs)
        flag = flags[0]
        assert str(e.value) == cli_error("analyze", phantom_file, "-o", out, *flags).replace(flag, flag[2:].replace("-", "_"), 1)
    for kwargs, flags in [({"bandwidth": 3}, ["--bandwidth", "3"]), ({"histogram_size": 4}, ["--histogram-size", "4"]),
                          ({"min_cluster_voxels": 2}, ["--min-cluster-voxels", "2"]),
                          ({"mode_merge_distance": -1}, ["--mode-merge-distance", "-1"])]:
        with pytest.raises(ValueError) as e:
            analysis.cluster(**kwargs)
        flag = flags[0]
        assert str(e.value) == cli_error("analyze", phantom_file, "-o", out, *flags).replace(flag, flag[2:].replace("-", "_"), 1)
    with pytest.raises(ValueError, match=r"^derivative cubic: unknown derivative kernel \(central, sobel, gaussian\)$"):
        lhvis.analyze(volume, derivative="cubic")
    with pytest.raises(TypeError, match="unexpected keyword argument 'bandwith'"):
        analysis.cluster(bandwith=0.2)
    with pytest.raises(TypeError, match="sigma: str is not a number"):
        lhvis.analyze(volume, sigma="wide")
    with pytest.raises(ValueError) as e:
        lhvis.trace(volume, 40, 0, 0)
    assert str(e.value) == cli_error("trace", phantom_file, "40", "0", "0", "--no-cache", "-o", work / "t.png")
    with pytest.raises(ValueError):
        analysis.classify_voxel(-1, 0, 0)


def test_timings_progress_and_a_cache(volume, work):
    events = []
    import threading
    main = threading.get_ident()
    a = lhvis.analyze(volume, progress=lambda stage, done, total: events.append((stage, done, total, threading.get_ident())))
    stages = {e[0] for e in events}
    assert {"gradient", "f''", "lh", "histogram"} <= stages  # the library's stage names
    assert all(e[3] == main for e in events)  # called on the calling thread, with the GIL
    assert any(e[1] == e[2] and e[0] == "lh" for e in events)  # each completed stage ends at its total
    assert {"derivatives", "lh", "histogram"} <= set(a.timings)
    assert a.lh_source == "computed"
    cache = work / "cache"
    first = lhvis.analyze(volume, cache_dir=cache)
    second = lhvis.analyze(volume, cache_dir=cache)
    assert first.lh_source == "computed" and second.lh_source == "the cache"
    assert np.array_equal(first.lh, second.lh) and np.array_equal(second.lh, a.lh)


def test_a_failing_progress_callback_stops_the_work(volume):
    def progress(stage, done, total):
        raise RuntimeError("stop here")
    with pytest.raises(RuntimeError, match="stop here"):
        lhvis.analyze(volume, progress=progress)
    with pytest.raises(TypeError, match="progress: expected a callable"):
        lhvis.analyze(volume, progress=3)


def test_a_progress_callback_that_calls_back_into_its_analysis_is_refused(analysis):
    def progress(stage, done, total):
        analysis.timings  # the session is busy with this very call: would wait for itself
    with pytest.raises(RuntimeError, match="this analysis is busy on this thread"):
        analysis.cluster(bandwidth=0.25, split_connected=True, progress=progress)
    assert analysis.cluster(bandwidth=0.25).clusters  # and the analysis is still usable


def test_the_method_and_bandwidth_choice_flags(volume, phantom_file, work):
    d = work / "analysis_method"
    run_cli("analyze", phantom_file, "-o", d, "--no-cache", "-q", "--method", "thesis", "--stable-bandwidth",
            "--opacity-by-size", "0.5", "--outputs", "classification")
    c = lhvis.analyze(volume, method="thesis").cluster(stable_bandwidth=True, opacity_by_size=0.5)
    assert c.to_dict() == json.loads((d / "clusters.json").read_text())
    assert c.transfer_function().to_json() == lhvis.TransferFunction.load(d / "tf.json").to_json()
    with pytest.raises(ValueError, match=r"^method plain: unknown method \(default, thesis\)$"):
        lhvis.analyze(volume, method="plain")


def test_issue_13_keywords(volume, phantom_file, work):
    d = work / "analysis_issue13"
    run_cli("analyze", phantom_file, "-o", d, "--no-cache", "-q", "--balance-visibility", "0", "--relative-threshold",
            "0.1", "--kernel-units", "mm", "--outputs", "classification")
    c = lhvis.analyze(volume, relative_threshold=0.1, kernel_units="mm").cluster(balance_visibility=0)
    assert c.to_dict() == json.loads((d / "clusters.json").read_text())
    assert c.transfer_function().to_json() == lhvis.TransferFunction.load(d / "tf.json").to_json()
    with pytest.raises(ValueError, match=r"^kernel_units inches: unknown kernel units \(auto, mm, voxels\)$"):
        lhvis.analyze(volume, kernel_units="inches")
    with pytest.raises(ValueError, match=r"^relative_threshold"):
        lhvis.analyze(volume, relative_threshold=2)
    d = work / "analysis_tails"
    run_cli("analyze", phantom_file, "-o", d, "--no-cache", "-q", "--tail-threshold", "0.005", "--tail-relative",
            "0.2", "--outputs", "classification")
    c = lhvis.analyze(volume, tail_threshold=0.005, tail_relative=0.2).cluster()
    assert c.to_dict() == json.loads((d / "clusters.json").read_text())
    with pytest.raises(ValueError, match=r"^tail_relative"):
        lhvis.analyze(volume, tail_relative=1)
    d = work / "analysis_tails_from_noise"
    run_cli("analyze", phantom_file, "-o", d, "--no-cache", "-q", "--no-tail-from-noise", "--despike", "0.4",
            "--outputs", "classification")
    a = lhvis.analyze(volume, tail_from_noise=False, despike=0.4)
    assert "tail_from_noise" not in a.parameters and "despike=0.4" in a.parameters
    assert a.cluster().to_dict() == json.loads((d / "clusters.json").read_text())
    assert "tail_from_noise=true" in lhvis.analyze(volume).parameters
    with pytest.raises(ValueError, match=r"^despike"):
        lhvis.analyze(volume, despike=2)
    d = work / "analysis_kernel_from_spread"
    run_cli("analyze", phantom_file, "-o", d, "--no-cache", "-q", "--no-kernel-from-spread", "--outputs", "classification")
    a = lhvis.analyze(volume, kernel_from_spread=False)
    assert "kernel_from_spread" not in a.parameters
    assert "kernel_from_spread=true" in lhvis.analyze(volume).parameters
    assert "kernel_from_spread" not in lhvis.analyze(volume, method="thesis").parameters
    assert a.cluster().to_dict() == json.loads((d / "clusters.json").read_text())
    d = work / "analysis_holders"
    run_cli("analyze", phantom_file, "-o", d, "--no-cache", "-q", "--no-holders-apart", "--holder-opacity", "0.3",
            "--outputs", "classification")
    c = lhvis.analyze(volume).cluster(holders_apart=False, holder_opacity=0.3)
    assert c.to_dict() == json.loads((d / "clusters.json").read_text())
    d = work / "analysis_basins"
    run_cli("analyze", phantom_file, "-o", d, "--no-cache", "-q", "--no-reclaim-boundary-bins", "--outputs",
            "classification")
    c = lhvis.analyze(volume).cluster(reclaim_boundary_bins=False)
    assert c.to_dict() == json.loads((d / "clusters.json").read_text())
    assert c.to_dict()["parameters"]["reclaim_boundary_bins"] is False
    d = work / "analysis_recover"
    run_cli("analyze", phantom_file, "-o", d, "--no-cache", "-q", "--no-recover-boundaries", "--outputs", "classification")
    c = lhvis.analyze(volume).cluster(recover_boundaries=False)
    assert c.to_dict() == json.loads((d / "clusters.json").read_text())
    assert c.to_dict()["parameters"]["recover_boundaries"] is False
    assert lhvis.analyze(volume).cluster().to_dict()["parameters"]["recover_boundaries"] is True
    d = work / "analysis_necks"
    run_cli("analyze", phantom_file, "-o", d, "--no-cache", "-q", "--no-split-holder-necks", "--outputs", "classification")
    c = lhvis.analyze(volume).cluster(split_holder_necks=False)
    assert c.to_dict() == json.loads((d / "clusters.json").read_text())
    assert c.to_dict()["parameters"]["split_holder_necks"] is False
    d = work / "analysis_modes"
    run_cli("analyze", phantom_file, "-o", d, "--no-cache", "-q", "--no-merge-misplaced-modes", "--no-fold-material-halos",
            "--no-fade-occluders", "--no-room-for-capped", "--outputs", "classification")
    c = lhvis.analyze(volume).cluster(merge_misplaced_modes=False, fold_material_halos=False, fade_occluders=False,
                                      room_for_capped=False)
    assert c.to_dict() == json.loads((d / "clusters.json").read_text())
    assert c.to_dict()["parameters"]["merge_misplaced_modes"] is False
    assert c.to_dict()["parameters"]["fold_material_halos"] is False
    assert c.transfer_function().to_json() == lhvis.TransferFunction.load(d / "tf.json").to_json()
    with pytest.raises(ValueError, match=r"^balance_visibility"):
        lhvis.analyze(volume).cluster(balance_visibility=-1)
    d = work / "analysis_merge_distance"
    run_cli("analyze", phantom_file, "-o", d, "--no-cache", "-q", "--mode-merge-distance", "1", "--outputs", "classification")
    c = lhvis.analyze(volume).cluster(mode_merge_distance=1)
    assert c.to_dict() == json.loads((d / "clusters.json").read_text())
    assert c.to_dict()["parameters"]["mode_merge_distance"] == 1
    assert lhvis.analyze(volume).cluster().to_dict()["parameters"]["mode_merge_distance"] == 2
    assert lhvis.analyze(volume, method="thesis").cluster().to_dict()["parameters"]["mode_merge_distance"] == 1


def test_thin_layers_as_the_command_line(work):
    """thin_layers takes values, (value, low, high) triples or --thin-layer's text: the thin layer
    phantom's one air|bone cluster becomes air|skin and skin|bone, as `lhvis analyze --thin-layer`."""
    phantom = work / "thin32.nrrd"
    run_cli("phantom", "--kind", "thinlayer", "--size", "32", "-o", phantom, "-q")
    volume = lhvis.read(phantom)
    d = work / "analysis_thin"
    run_cli("analyze", phantom, "-o", d, "--no-cache", "-q", "--thin-layer", "100", "--thin-layer", "50:20:100",
            "--outputs", "classification")
    expected = json.loads((d / "clusters.json").read_text())
    for layers in ([100, (50, 20, 100)], ["100", "50:20:100"], (100.0, [50, 20, 100])):
        assert lhvis.analyze(volume, thin_layers=layers).cluster().to_dict() == expected
    names = sorted(c["name"] for c in lhvis.analyze(volume, thin_layers=[100]).cluster().to_dict()["clusters"]
                   if c["name"].startswith("boundary"))
    # Air|skin and skin|bone, the skin's side at its value (to a histogram bin).
    ends = sorted(float(x) for n in names for x in n.split()[1].split("|"))
    assert len(names) == 2 and abs(ends[1] - 100) <= 2 and abs(ends[2] - 100) <= 2, names
    plain = [c for c in lhvis.analyze(volume).cluster().to_dict()["clusters"] if c["name"].startswith("boundary")]
    assert len(plain) == 1
    with pytest.raises(ValueError, match=r"^thin_layers"):
        lhvis.analyze(volume, thin_layers=[(100, 150, 200)])
    with pytest.raises(ValueError, match=r"^thin_layers"):
        lhvis.analyze(volume, thin_layers=["skin"])
    with pytest.raises(TypeError, match=r"^thin_layers"):
        lhvis.analyze(volume, thin_layers="100")
