"""lhvis.read, lhvis.Volume, lhvis.write and lhvis.phantom: the same voxels as the command line's
files, views without copies, lifetimes, and bad arrays refused with ValueError."""
import gc
import sys

import numpy as np
import pytest

import lhvis
from conftest import cli_error, read_nrrd, run_cli


def test_read_gives_the_files_voxels_and_geometry(volume, phantom_file):
    header, expected = read_nrrd(phantom_file)
    assert volume.array.shape == (40, 40, 40) == volume.shape
    assert volume.dims == (40, 40, 40)
    assert volume.array.dtype == np.uint8 and volume.dtype == "uint8"
    assert np.array_equal(volume.array, expected)
    assert volume.spacing == (1.0, 1.0, 1.0) and volume.origin == (0.0, 0.0, 0.0)
    assert np.array_equal(volume.direction, np.eye(3))
    assert volume.format == "NRRD" and volume.path == str(phantom_file)
    assert volume.range == (float(expected.min()), float(expected.max()))


def test_phantom_matches_the_command_line(phantom_file, work):
    assert np.array_equal(lhvis.phantom("nested", size=40).array, read_nrrd(phantom_file)[1])
    p = work / "junction_int16.nrrd"
    run_cli("phantom", "--kind", "junction", "--size", "24,20,16", "--type", "int16", "--spacing", "1,2,0.5", "-o", p, "-q")
    v = lhvis.phantom("junction", size=(24, 20, 16), type="int16", spacing=(1, 2, 0.5))
    r = lhvis.read(p)
    assert v.shape == (16, 20, 24) and v.spacing == (1.0, 2.0, 0.5) == r.spacing
    assert np.array_equal(v.array, r.array)
    # The kind-specific keywords: the holder's tilt, the skin's thickness; each refused elsewhere.
    for kind, flag, keyword, value in (("container", "--tilt", "tilt", 10), ("thinlayer", "--layer", "layer", 4)):
        t = work / f"{kind}_{keyword}.nrrd"
        run_cli("phantom", "--kind", kind, flag, str(value), "--size", "32", "-o", t, "-q")
        changed = lhvis.phantom(kind, size=32, **{keyword: value})
        assert np.array_equal(changed.array, lhvis.read(t).array)
        assert not np.array_equal(changed.array, lhvis.phantom(kind, size=32).array)
        with pytest.raises(ValueError, match=keyword):
            lhvis.phantom("nested", size=8, **{keyword: value})


def test_read_array_is_a_read_only_view_that_outlives_the_volume(phantom_file):
    v = lhvis.read(phantom_file)
    a, b = v.array, v.array
    assert np.shares_memory(a, b)  # both view the volume's memory, neither is a copy
    assert not a.flags.owndata and not a.flags.writeable
    copy = a.copy()
    with pytest.raises(ValueError):
        a[0, 0, 0] = 1
    del v, b
    gc.collect()
    assert np.array_equal(a, copy)  # the capsule keeps the voxels alive


def test_volume_wraps_an_array_without_a_copy():
    rng = np.random.default_rng(3)
    for dtype in (np.uint8, np.int8, np.uint16, np.int16, np.uint32, np.int32, np.float32):
        arr = (rng.random((5, 6, 7)) * 100).astype(dtype)
        before = sys.getrefcount(arr)
        v = lhvis.Volume(arr, spacing=(0.5, 1, 2), origin=(1, 2, 3))
        assert sys.getrefcount(arr) == before + 1  # the volume holds the array
        assert np.shares_memory(v.array, arr)
        assert v.array.__array_interface__["data"][0] == arr.__array_interface__["data"][0]
        assert v.dtype == np.dtype(dtype).name and v.shape == (5, 6, 7) and v.dims == (7, 6, 5)
        assert v.spacing == (0.5, 1.0, 2.0) and v.origin == (1.0, 2.0, 3.0)
        view = v.array
        del v
        gc.collect()
        assert sys.getrefcount(arr) == before + 1  # view's capsule still holds the volume
        del view
        gc.collect()
        assert sys.getrefcount(arr) == before  # and nothing else is left


def test_volume_converts_float64_with_a_copy():
    arr = np.linspace(0, 1, 4 * 5 * 6).reshape(4, 5, 6)
    v = lhvis.Volume(arr)
    assert v.dtype == "float32" and not np.shares_memory(v.array, arr)
    assert np.array_equal(v.array, arr.astype(np.float32))
    assert v.notes == ["float64 voxels converted to float32"]


@pytest.mark.parametrize("make, message", [
    (lambda: np.zeros((4, 4), np.uint8), "array: expected 3 dimensions (z, y, x), got 2"),
    (lambda: np.zeros((4, 4, 4, 2), np.uint8), "array: expected 3 dimensions (z, y, x), got 4"),
    (lambda: np.zeros((4, 0, 4), np.uint8), "array: every side must be at least 1, got shape (4, 0, 4)"),
    (lambda: np.zeros((4, 4, 8), np.uint8)[:, :, ::2], "array: not C-contiguous"),
    (lambda: np.zeros((4, 4, 4), np.uint8).transpose(), "array: not C-contiguous"),
    (lambda: np.zeros((4, 4, 4), np.int64), "array: unsupported dtype int64"),
    (lambda: np.zeros((4, 4, 4), bool), "array: unsupported dtype bool"),
    (lambda: np.zeros((4, 4, 4), np.complex64), "array: unsupported dtype complex64"),
    (lambda: np.zeros((4, 4, 4), ">u2"), "array: big-endian dtype"),
])
def test_bad_arrays_are_value_errors(make, message):
    with pytest.raises(ValueError) as e:
        lhvis.Volume(make())
    assert str(e.value).startswith(message)


def test_nan_and_infinite_voxels_are_refused_like_the_readers():
    arr = np.ones((3, 4, 5), np.float32)
    arr[1, 2, 3] = np.nan
    arr[2, 0, 0] = np.inf
    with pytest.raises(ValueError, match=r"array: 2 float voxels are NaN or infinite \(the first at x=3 y=2 z=1\)"):
        lhvis.Volume(arr)
    # An array changed after it became a volume is checked again before any work.
    ok = np.ones((8, 8, 8), np.float32)
    v = lhvis.Volume(ok)
    ok[0, 0, 1] = np.nan
    with pytest.raises(ValueError, match=r"volume: 1 float voxel is NaN or infinite \(the first at x=1 y=0 z=0\)"):
        lhvis.analyze(v)


def test_bad_geometry_and_types():
    arr = np.zeros((2, 2, 2), np.uint8)
    with pytest.raises(ValueError, match="spacing: 1 0 1: must be positive and finite"):
        lhvis.Volume(arr, spacing=(1, 0, 1))
    with pytest.raises(ValueError, match="spacing: expected three numbers"):
        lhvis.Volume(arr, spacing=(1, 1))
    with pytest.raises(ValueError, match="direction: expected a 3x3 matrix"):
        lhvis.Volume(arr, direction=np.eye(2))
    with pytest.raises(TypeError, match="array: expected a numpy array"):
        lhvis.Volume([[[1]]])


def test_write_and_read_back_nrrd_and_metaimage(work):
    arr = (np.arange(6 * 7 * 8) % 251).astype(np.int16).reshape(6, 7, 8)
    direction = np.array([[0, 1, 0], [1, 0, 0], [0, 0, 1]], float)
    v = lhvis.Volume(arr, spacing=(0.5, 0.75, 2.0), origin=(-10, 5, 2.5), direction=direction)
    for name in ("w.nrrd", "w.mha", "w.mhd"):
        path = work / name
        lhvis.write(path, v)
        back = lhvis.read(path)
        assert np.array_equal(back.array, arr) and back.array.dtype == np.int16
        assert back.spacing == (0.5, 0.75, 2.0) and back.origin == (-10.0, 5.0, 2.5)
        assert np.array_equal(back.direction, direction)
    # An array directly, read back by an independent NRRD reader.
    lhvis.write(work / "a.nrrd", arr, spacing=(1, 2, 3))
    header, again = read_nrrd(work / "a.nrrd")
    assert np.array_equal(again, arr) and header["type"] == "int16"


def test_read_errors_carry_the_command_lines_message(work):
    missing = work / "missing.nrrd"
    with pytest.raises(FileNotFoundError) as e:
        lhvis.read(missing)
    assert str(e.value) == cli_error("info", missing)
    bad = work / "bad.nrrd"
    bad.write_bytes(b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 10 10 10\nencoding: raw\n\n" + bytes(20))
    with pytest.raises(ValueError) as e:
        lhvis.read(bad)
    assert str(e.value) == cli_error("info", bad)
    raw = work / "r.raw"
    raw.write_bytes(bytes(100))
    with pytest.raises(ValueError) as e:
        lhvis.read(raw, raw="10x10xq:uint8")
    assert str(e.value) == cli_error("info", raw, "--raw", "10x10xq:uint8")
    with pytest.raises(FileNotFoundError) as e:
        lhvis.write(work / "no" / "such" / "x.nrrd", np.zeros((2, 2, 2), np.uint8))
    assert str(e.value) == cli_error("phantom", "-o", work / "no" / "such" / "x.nrrd")


def test_read_raw_with_spacing(work):
    arr = (np.arange(4 * 5 * 6) % 200).astype(">u2").reshape(4, 5, 6)
    p = work / "big.raw"
    p.write_bytes(b"\0" * 16 + arr.tobytes())
    v = lhvis.read(p, raw="6x5x4:uint16:big:skip=16", spacing=(2, 2, 3))
    assert v.format == "raw" and v.spacing == (2.0, 2.0, 3.0)
    assert np.array_equal(v.array, arr.astype(np.uint16))
