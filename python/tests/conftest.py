"""Fixtures of the Python tests: the lhvis program (LHVIS_EXE, set by CTest), phantoms and analysis
folders it wrote, and readers for its NRRD and PNG files that do not use lhvis (the comparisons
would prove nothing if both sides came from the module)."""
import gzip
import os
import pathlib
import struct
import subprocess
import zlib

import numpy as np
import pytest

import lhvis

REPO = pathlib.Path(os.environ.get("LHVIS_SOURCE_DIR", pathlib.Path(__file__).resolve().parents[2]))


def lhvis_exe():
    exe = os.environ.get("LHVIS_EXE")
    if exe:
        return exe
    for preset in ("release", "debug"):
        p = REPO / "build" / preset / "src" / "lhvis"
        if p.exists():
            return str(p)
    pytest.skip("the lhvis program was not found: set LHVIS_EXE (CTest does)")


def run_cli(*args, check=True):
    """Runs `lhvis ARGS`; returns the completed process (text)."""
    r = subprocess.run([lhvis_exe(), *map(str, args)], capture_output=True, text=True)
    if check and r.returncode != 0:
        raise AssertionError(f"lhvis {' '.join(map(str, args))} failed ({r.returncode}): {r.stderr}")
    return r


def cli_error(*args):
    """The one line `lhvis ARGS` prints on bad input, without the "lhvis: " prefix."""
    r = run_cli(*args, check=False)
    assert r.returncode == 2, (r.returncode, r.stderr)
    line = r.stderr.strip()
    assert line.startswith("lhvis: ")
    return line[len("lhvis: "):]


def data_dir():
    """The real scans: $LHVIS_DATA_DIR, else ../shared/data next to the repository (as the C++ tests)."""
    d = os.environ.get("LHVIS_DATA_DIR")
    candidates = [pathlib.Path(d)] if d else [REPO.parent / "shared" / "data", REPO.parents[1] / "shared" / "data"]
    for c in candidates:
        if c.is_dir():
            return c
    return None


_NRRD_TYPES = {"uint8": "u1", "uchar": "u1", "int8": "i1", "uint16": "u2", "ushort": "u2", "int16": "i2", "short": "i2",
               "uint32": "u4", "uint": "u4", "int32": "i4", "int": "i4", "float": "f4", "double": "f8"}


def read_nrrd(path):
    """A NRRD with attached data (raw or gzip) as (header dict, array in file order reversed: the last
    axis fastest, so sizes "2 X Y Z" give shape (Z, Y, X, 2))."""
    data = pathlib.Path(path).read_bytes()
    end = data.index(b"\n\n")
    header = {}
    for line in data[:end].decode().splitlines()[1:]:
        if line.startswith("#") or ": " not in line:
            continue
        k, v = line.split(": ", 1)
        header[k] = v
    payload = data[end + 2:]
    if header.get("encoding") == "gzip":
        payload = gzip.decompress(payload)
    else:
        assert header.get("encoding") == "raw", header
    endian = "<" if header.get("endian", "little") == "little" else ">"
    dtype = np.dtype(endian + _NRRD_TYPES[header["type"]])
    sizes = [int(s) for s in header["sizes"].split()]
    a = np.frombuffer(payload, dtype=dtype, count=int(np.prod(sizes)))
    return header, a.reshape(sizes[::-1])


def read_png(path):
    """An 8-bit, non-interlaced PNG (what lhvis writes) decoded with zlib: (h, w, channels) uint8."""
    data = pathlib.Path(path).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat, ihdr = 8, b"", None
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos:pos + 4])
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        pos += 12 + n
        if kind == b"IHDR":
            ihdr = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += body
    w, h, depth, color, _, _, interlace = ihdr
    assert depth == 8 and interlace == 0
    ch = {0: 1, 2: 3, 4: 2, 6: 4}[color]
    raw = zlib.decompress(idat)
    stride = w * ch
    out = np.zeros((h, stride), np.uint8)
    prev = np.zeros(stride, np.int32)
    for y in range(h):
        f = raw[y * (stride + 1)]
        line = np.frombuffer(raw, np.uint8, stride, y * (stride + 1) + 1).astype(np.int32)
        cur = np.zeros(stride, np.int32)
        for x in range(stride):
            a = cur[x - ch] if x >= ch else 0
            b = prev[x]
            c = prev[x - ch] if x >= ch else 0
            if f == 0:
                p = 0
            elif f == 1:
                p = a
            elif f == 2:
                p = b
            elif f == 3:
                p = (a + b) // 2
            else:
                pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                p = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
            cur[x] = (line[x] + p) & 255
        out[y] = cur
        prev = cur
    return out.reshape(h, w, ch)


@pytest.fixture(scope="session")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("lhvis_python")


@pytest.fixture(scope="session")
def phantom_file(work):
    """A 40^3 nested-spheres phantom written by `lhvis phantom`."""
    p = work / "nested.nrrd"
    run_cli("phantom", "--kind", "nested", "--size", "40", "-o", p, "-q")
    return p


@pytest.fixture(scope="session")
def analysis_dir(work, phantom_file):
    """`lhvis analyze` of the phantom with the defaults (no cache)."""
    d = work / "analysis"
    run_cli("analyze", phantom_file, "-o", d, "--no-cache", "-q")
    return d


@pytest.fixture(scope="session")
def volume(phantom_file):
    return lhvis.read(phantom_file)


@pytest.fixture(scope="session")
def analysis(volume):
    return lhvis.analyze(volume)
