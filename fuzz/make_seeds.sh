#!/usr/bin/env bash
# Writes the seed corpora of the fuzz harnesses into OUT/<harness>/: small valid inputs of every
# format (tiny `lhvis phantom` volumes, hand-made NRRD/NIfTI/MetaImage/DICOM files), the headers of
# the shared scans in ../shared/data when that folder exists (their fields kept, their sizes cut to a
# few voxels so the seeds stay valid and small; nothing of a scan's voxels is copied), transfer
# functions, ParaView presets and viewer scripts. Multi-file inputs join their files with the
# separator of fuzz/fuzz_common.hpp ("\n--LHVIS-FUZZ-SPLIT--\n").
#
#   fuzz/make_seeds.sh LHVIS_EXE OUT [SHARED_DATA]
set -euo pipefail
lhvis=${1:?usage: make_seeds.sh LHVIS_EXE OUT [SHARED_DATA]}
out=${2:?usage: make_seeds.sh LHVIS_EXE OUT [SHARED_DATA]}
here=$(cd "$(dirname "$0")" && pwd)
shared=${3:-$here/../../shared/data}
py=/usr/bin/python3
[ -x "$py" ] || py=python3

rm -rf "$out"
mkdir -p "$out"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# Tiny phantoms through lhvis' own writers: gzip NRRD, compressed .mha, .mhd + .zraw.
for t in uint8 int16 float32; do
  "$lhvis" phantom --kind nested --size 6,5,4 --type "$t" --quiet -o "$tmp/p_$t.nrrd"
  "$lhvis" phantom --kind balls --size 5,4,3 --type "$t" --quiet -o "$tmp/p_$t.mha"
  "$lhvis" phantom --kind junction --size 4,4,4 --type "$t" --quiet -o "$tmp/p_$t.mhd"
done

"$py" - "$tmp" "$out" "$shared" <<'PY'
import gzip, os, re, struct, sys, zlib
tmp, out, shared = sys.argv[1], sys.argv[2], sys.argv[3]
SPLIT = b"\n--LHVIS-FUZZ-SPLIT--\n"

def put(harness, name, data):
    d = os.path.join(out, harness)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)

def rd(p):
    with open(p, "rb") as f:
        return f.read()

def ramp(n, size):
    return bytes((i * 37 + 11) & 0xFF for i in range(n * size))

# --- NRRD, attached
for t in ("uint8", "int16", "float32"):
    put("nrrd", f"phantom_gzip_{t}.nrrd", rd(f"{tmp}/p_{t}.nrrd"))
def nrrd_header(t, sizes, enc, extra=""):
    return (f"NRRD0004\ntype: {t}\ndimension: 3\nsizes: {sizes}\nspace: left-posterior-superior\n"
            f"space directions: (1,0,0) (0,1.5,0) (0,0,2)\nspace origin: (-3,4,5.5)\nencoding: {enc}\n"
            f"endian: little\n{extra}\n").encode()
put("nrrd", "raw_uint16.nrrd", nrrd_header("uint16", "4 3 2", "raw") + ramp(24, 2))
put("nrrd", "raw_int8.nrrd", nrrd_header("int8", "3 3 3", "raw") + ramp(27, 1))
put("nrrd", "raw_float64.nrrd", nrrd_header("double", "2 2 2", "raw") + b"".join(struct.pack("<d", i * 0.5) for i in range(8)))
put("nrrd", "ascii_short.nrrd", nrrd_header("short", "2 2 2", "ascii") + b" ".join(str(i * 100 - 300).encode() for i in range(8)) + b"\n")
put("nrrd", "hex_uchar.nrrd", nrrd_header("uchar", "2 2 2", "hex") + ramp(8, 1).hex().encode() + b"\n")
put("nrrd", "gzip_uint8.nrrd", nrrd_header("uint8", "4 4 2", "gzip") + gzip.compress(ramp(32, 1)))
put("nrrd", "big_int32.nrrd", nrrd_header("int32", "2 2 2", "raw").replace(b"endian: little", b"endian: big")
    + b"".join(struct.pack(">i", i * 1000) for i in range(8)))
put("nrrd", "spacings.nrrd", b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nspacings: 0.5 0.5 2\nencoding: raw\n"
    b"key:=value\n# comment\n\n" + ramp(8, 1))

# --- NRRD, detached: header SPLIT data (the header names in.raw or in.raw.gz)
def nhdr(t, sizes, enc, datafile, extra=""):
    return (f"NRRD0004\ntype: {t}\ndimension: 3\nsizes: {sizes}\nspacings: 1 1 2\nencoding: {enc}\n"
            f"endian: little\n{extra}data file: {datafile}\n").encode()
put("nrrd_detached", "raw_int16.nhdr", nhdr("int16", "3 3 2", "raw", "in.raw") + SPLIT + ramp(18, 2))
put("nrrd_detached", "gzip_uint8.nhdr", nhdr("uint8", "4 2 2", "gzip", "in.raw.gz") + SPLIT + b"" + SPLIT + gzip.compress(ramp(16, 1)))
put("nrrd_detached", "skip_uint8.nhdr", nhdr("uint8", "2 2 2", "raw", "in.raw", "byte skip: 4\n") + SPLIT + b"JUNK" + ramp(8, 1))
put("nrrd_detached", "list.nhdr", nhdr("uint8", "2 2 2", "raw", "LIST").rstrip(b"\n") + b"\nin.raw\nin.002\n" + SPLIT + ramp(4, 1) + SPLIT + b"" + SPLIT + ramp(4, 1))

# --- MetaImage: .mha alone, or .mhd SPLIT data (written as both in.raw and in.zraw)
for t in ("uint8", "int16", "float32"):
    put("metaimage", f"phantom_{t}.mha", rd(f"{tmp}/p_{t}.mha"))
    hdr = re.sub(rb"ElementDataFile = .*", b"ElementDataFile = in.zraw", rd(f"{tmp}/p_{t}.mhd"))
    put("metaimage", f"phantom_{t}.mhd", hdr + SPLIT + rd(f"{tmp}/p_{t}.zraw"))
def mhd(t, dims, datafile, extra=""):
    return (f"ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\n"
            f"CompressedData = False\nTransformMatrix = 1 0 0 0 1 0 0 0 1\nOffset = 0 0 0\n{extra}"
            f"ElementSpacing = 1 1 2.5\nDimSize = {dims}\nElementType = {t}\nElementDataFile = {datafile}\n").encode()
put("metaimage", "raw_short.mha", mhd("MET_SHORT", "3 2 2", "LOCAL") + ramp(12, 2))
put("metaimage", "raw_ushort.mhd", mhd("MET_USHORT", "2 2 3", "in.raw") + SPLIT + ramp(12, 2))
put("metaimage", "raw_double.mha", mhd("MET_DOUBLE", "2 2 1", "LOCAL", "ElementNumberOfChannels = 1\n") + struct.pack("<4d", 1, 2, 3, 4))

# --- NIfTI-1: .nii, .nii.gz (input starts with gzip's magic), .hdr SPLIT .img
def nifti(datatype, bitpix, dims, data, single=True, qform=True):
    h = bytearray(348)
    struct.pack_into("<i", h, 0, 348)
    struct.pack_into("<8h", h, 40, 3, *dims, 1, 1, 1, 1)
    struct.pack_into("<hh", h, 70, datatype, bitpix)
    struct.pack_into("<8f", h, 76, 1, 0.8, 0.9, 2.0, 1, 1, 1, 1)
    struct.pack_into("<f", h, 108, 352.0 if single else 0.0)
    struct.pack_into("<ff", h, 112, 1.0, 0.0)
    h[123] = 2  # mm
    if qform:
        struct.pack_into("<hh", h, 252, 1, 1)
        struct.pack_into("<6f", h, 256, 0, 0, 0, -10, 5, 3)
        struct.pack_into("<12f", h, 280, 0.8, 0, 0, -10, 0, 0.9, 0, 5, 0, 0, 2.0, 3)
    h[344:348] = b"n+1\0" if single else b"ni1\0"
    return bytes(h) + (b"\0\0\0\0" + data if single else b"")
put("nifti", "uint8.nii", nifti(2, 8, (4, 3, 2), ramp(24, 1)))
put("nifti", "int16.nii", nifti(4, 16, (3, 3, 2), ramp(18, 2)))
put("nifti", "float32.nii", nifti(16, 32, (2, 2, 2), struct.pack("<8f", *[i * 0.25 for i in range(8)]), qform=False))
put("nifti", "int16.nii.gz", gzip.compress(nifti(4, 16, (2, 3, 2), ramp(12, 2))))
put("nifti", "pair_uint16.hdr", nifti(512, 16, (2, 2, 2), b"", single=False) + SPLIT + ramp(8, 2))

# --- DICOM: explicit VR little endian slices
def el(group, elem, vr, value):
    if isinstance(value, str):
        value = value.encode()
        if len(value) % 2:
            value += b"\0" if vr == "UI" else b" "
    tag = struct.pack("<HH", group, elem) + vr.encode()
    if vr in ("OB", "OW", "SQ", "UN", "UT"):
        return tag + b"\0\0" + struct.pack("<I", len(value)) + value
    return tag + struct.pack("<H", len(value)) + value
def us(v):
    return struct.pack("<H", v)
def dicom(rows, cols, z, instance, series="1.2.826.0.1.3680043.2.1125.7.1", pixels=None, signed=True, slope="1",
          intercept="-1024", orient="1\\0\\0\\0\\1\\0"):
    sop = f"1.2.826.0.1.3680043.2.1125.7.2.{instance}"
    meta = (el(0x0002, 0x0001, "OB", b"\0\1") + el(0x0002, 0x0002, "UI", "1.2.840.10008.5.1.4.1.1.2") +
            el(0x0002, 0x0003, "UI", sop) + el(0x0002, 0x0010, "UI", "1.2.840.10008.1.2.1") +
            el(0x0002, 0x0012, "UI", "1.2.826.0.1.3680043.2.1125.7"))
    meta = el(0x0002, 0x0000, "UL", struct.pack("<I", len(meta))) + meta
    if pixels is None:
        pixels = ramp(rows * cols, 2)
    ds = (el(0x0008, 0x0016, "UI", "1.2.840.10008.5.1.4.1.1.2") + el(0x0008, 0x0018, "UI", sop) +
          el(0x0008, 0x0060, "CS", "CT") + el(0x0010, 0x0010, "PN", "FUZZ^SEED") +
          el(0x0020, 0x000D, "UI", "1.2.826.0.1.3680043.2.1125.7.3") + el(0x0020, 0x000E, "UI", series) +
          el(0x0020, 0x0013, "IS", str(instance)) + el(0x0020, 0x0032, "DS", f"-4\\-4\\{z}") +
          el(0x0020, 0x0037, "DS", orient) + el(0x0028, 0x0002, "US", us(1)) +
          el(0x0028, 0x0004, "CS", "MONOCHROME2") + el(0x0028, 0x0010, "US", us(rows)) +
          el(0x0028, 0x0011, "US", us(cols)) + el(0x0028, 0x0030, "DS", "0.5\\0.5") +
          el(0x0028, 0x0100, "US", us(16)) + el(0x0028, 0x0101, "US", us(12)) + el(0x0028, 0x0102, "US", us(11)) +
          el(0x0028, 0x0103, "US", us(1 if signed else 0)) + el(0x0028, 0x1052, "DS", intercept) +
          el(0x0028, 0x1053, "DS", slope) + el(0x7FE0, 0x0010, "OW", pixels))
    return b"\0" * 128 + b"DICM" + meta + ds
put("dicom_file", "ct_8x6.dcm", dicom(6, 8, 0, 1))
put("dicom_file", "ct_unsigned.dcm", dicom(4, 4, 2.5, 2, signed=False, intercept="0"))
put("dicom_file", "ct_rescaled.dcm", dicom(4, 4, 0, 3, slope="0.5", intercept="-10.25"))
put("dicom_folder", "three.dcmset", SPLIT.join(dicom(6, 5, z * 1.5, i + 1) for i, z in enumerate((2, 0, 1))))
put("dicom_folder", "oblique.dcmset", SPLIT.join(dicom(4, 4, z, z + 1, orient="1\\0\\0\\0\\0.8\\0.6") for z in range(3)))
put("dicom_folder", "two_series.dcmset", SPLIT.join([dicom(4, 4, 0, 1), dicom(4, 4, 1, 2),
                                                      dicom(4, 4, 0, 1, series="1.2.3.4"), dicom(4, 4, 1, 2, series="1.2.3.4")]))
put("dicom_folder", "gap.dcmset", SPLIT.join(dicom(4, 4, z, z + 1) for z in (0, 1, 3, 4)))

# --- raw: first line a --raw spec, then the file
put("raw_spec", "uint8.raw", b"4x3x2:uint8\n" + ramp(24, 1))
put("raw_spec", "int16_big_skip.raw", b"2x2x2:int16:big:skip=6\n" + b"HEADER" + ramp(8, 2))
put("raw_spec", "float32_little.raw", b"2x2x1:float32:little\n" + struct.pack("<4f", 0, 1.5, -2, 3))
put("raw_spec", "uint16.raw", b"3x1x2:uint16\n" + ramp(6, 2))
put("raw_spec", "int32.raw", b"1x1x3:int32:little:skip=0\n" + ramp(3, 4))

# --- the shared scans' headers, their sizes cut to a few voxels (only when ../shared/data exists)
def small_nrrd(text, harness, name, detached):
    text = re.sub(rb"(?m)^sizes:.*$", b"sizes: 3 2 2", text)
    text = re.sub(rb"(?m)^encoding:.*$", b"encoding: raw", text)
    text = re.sub(rb"(?m)^data file:.*$", b"data file: in.raw", text)
    t = re.search(rb"(?m)^type:\s*(.*)$", text).group(1).strip()
    size = {b"int16": 2, b"short": 2, b"unsigned short": 2, b"uint16": 2, b"float": 4, b"int": 4}.get(t, 1)
    data = ramp(12, size)
    put(harness, name, text + (SPLIT if detached else b"\n") + data)
if os.path.isdir(shared):
    for root, _, files in sorted(os.walk(shared)):
        for f in sorted(files):
            p = os.path.join(root, f)
            if f.endswith(".nhdr"):
                small_nrrd(rd(p), "nrrd_detached", "shared_" + f, True)
            elif f.endswith(".nrrd"):
                with open(p, "rb") as fh:
                    head = fh.read(8192)
                small_nrrd(head.split(b"\n\n")[0] + b"\n", "nrrd", "shared_" + f, False)
            elif f.endswith(".mha"):
                with open(p, "rb") as fh:
                    head = fh.read(8192)
                head = head[:head.index(b"ElementDataFile")]
                head = re.sub(rb"CompressedData = True", b"CompressedData = False", head)
                head = re.sub(rb"CompressedDataSize = .*\n", b"", head)
                head = re.sub(rb"DimSize = .*", b"DimSize = 3 2 2", head)
                put("metaimage", "shared_" + f, head + b"ElementDataFile = LOCAL\n" + ramp(12, 1))
            elif f.endswith(".nii.gz"):
                with gzip.open(p, "rb") as fh:
                    h = bytearray(fh.read(352))
                struct.pack_into("<h", h, 40, 3)
                struct.pack_into("<3h", h, 42, 3, 2, 2)
                struct.pack_into("<f", h, 108, 352.0)
                bitpix = struct.unpack_from("<h", h, 72)[0]
                h += ramp(12, max(1, bitpix // 8))
                put("nifti", "shared_" + f[:-3], bytes(h))
                put("nifti", "shared_" + f, gzip.compress(bytes(h)))
            elif f.endswith(".dcm") and f in ("1-001.dcm", "1-002.dcm"):
                # The tags before the pixel data, then a 2x2 slice in place of the scan's pixels.
                b = rd(p)
                at = b.rfind(b"\xe0\x7f\x10\x00")
                if at > 0:
                    head = bytearray(b[:at])
                    explicit = b[at + 4:at + 6] in (b"OW", b"OB")
                    for tag in (b"\x28\x00\x10\x00", b"\x28\x00\x11\x00"):  # rows, columns: 2
                        i = head.find(tag + (b"US\x02\x00" if explicit else b"\x02\x00\x00\x00"))
                        if i > 0:
                            struct.pack_into("<H", head, i + 8, 2)
                    px = bytes(head) + b"\xe0\x7f\x10\x00" + (b"OW\0\0" if explicit else b"") + struct.pack("<I", 8) + ramp(4, 2)
                    put("dicom_file", "shared_" + f, px)
                    put("dicom_folder", "shared_" + f + "set", px)
PY

# --- transfer functions (lhvis-tf JSON)
mkdir -p "$out/tf_json" "$out/paraview_preset" "$out/view_script"
cat >"$out/tf_json/1d.json" <<'JSON'
{"format": "lhvis-tf", "version": 1, "kind": "1d", "name": "bone",
 "points": [{"value": 0, "color": [0, 0, 0], "opacity": 0},
            {"value": 400, "color": [0.9, 0.5, 0.3], "opacity": 0.1},
            {"value": 1250, "color": [1, 0.97, 0.9], "opacity": 0.8}]}
JSON
cat >"$out/tf_json/2d.json" <<'JSON'
{"format": "lhvis-tf", "version": 1, "kind": "2d", "name": "arch",
 "widgets": [{"name": "arch", "color": [1, 1, 1], "opacity": 0.3, "polygon": [[100, 0], [180, 0], [140, 55]]},
             {"name": "b", "color": [0.2, 0.4, 1], "opacity": 1, "polygon": [[0, 0], [50, 10], [40, 60], [5, 30]]}]}
JSON
cat >"$out/tf_json/lh.json" <<'JSON'
{"format": "lhvis-tf", "version": 1, "kind": "lh", "name": "lh",
 "grid": {"width": 4, "height": 4, "low_range": [0, 255], "high_range": [0, 255]},
 "histogram": "standard",
 "bins": {"encoding": "rle", "runs": [-1, 5, 3, 2, -1, 4, 7, 5]},
 "clusters": [{"id": 3, "name": "boundary 20-200", "color": [0.95, 0.5, 0.2], "opacity": 0.5,
               "visible": true, "mode": [20, 200], "weight": 12345},
              {"id": 7, "name": "bone", "color": [1, 1, 1], "opacity": 1, "visible": false, "mode": [200, 250], "weight": 3}],
 "dilation": 3,
 "gradient_weighting": {"enabled": true, "percentile": 99, "reference": 0},
 "edits": [{"shape": "rectangle", "corners": [[10, 20], [30, 40]], "color": [0, 1, 0], "opacity": 0.25},
           {"shape": "polygon", "vertices": [[0, 0], [50, 0], [0, 50]], "color": [0, 0, 0], "opacity": 0}],
 "metadata": {"source": "fuzz seed", "n": [1, 2, 3]}}
JSON
# --- ParaView presets
cat >"$out/paraview_preset/list.json" <<'JSON'
[{"Name": "test", "ColorSpace": "RGB",
  "RGBPoints": [0, 0, 0, 1,  100, 1, 0, 0],
  "Points": [0, 0, 0.5, 0,  50, 0.8, 0.5, 0,  100, 0.2, 0.5, 0]}]
JSON
cat >"$out/paraview_preset/diverging.json" <<'JSON'
{"Name": "Cool to Warm", "ColorSpace": "Diverging",
 "RGBPoints": [0, 0.231373, 0.298039, 0.752941, 1, 0.705882, 0.0156863, 0.14902]}
JSON
cat >"$out/paraview_preset/step_midpoint.json" <<'JSON'
[{"Name": "a", "ColorSpace": "Step", "RGBPoints": [0, 1, 0, 0,  10, 0, 0, 1]},
 {"Name": "m", "ColorSpace": "Lab", "RGBPoints": [0, 1, 1, 1,  50, 0.5, 0.2, 0.1,  100, 1, 1, 1],
  "Points": [0, 0, 0.25, 0,  100, 1, 0.5, 0.7]},
 {"Name": "h", "ColorSpace": "HSV", "RGBPoints": [-1, 0, 0, 0,  0.25, 0.2, 0.8, 0.1,  1, 1, 1, 1]}]
JSON
# --- viewer scripts (docs/viewer.md)
cat >"$out/view_script/all.txt" <<'TXT'
# every command once
open volume.nrrd
wait
click 10 20 5
shift-click 1 2 3
clear-selection
bandwidth 0.05
kernel epanechnikov
kernel normal
mirrored on
split off
orbit 30 -10
rotate 5 5
pan 0.1 -0.2
zoom 1.5
reset-camera
mode mip
shading on
step 0.5
slice axial 12
slice sagittal 0
window 400 40
overlay 0.5
lh-view mirrored
tf tf.json
save-tf out.json
tf-mode 2d
tf1d-add 100 1 0 0 0.5
tf1d-move 0 120 0.4
tf1d-color 0 0 1 0 1
tf1d-delete 0
tf2d-add 1 0 0 0.5 0 0 10 0 5 8
tf2d-move 0 1 3 4
tf2d-color 0 1 1 0 1
tf2d-delete 0
cluster 3 visible off
cluster 3 opacity 0.2
cluster 3 color 1 0 0
merge 4 3
dilation 5
gradient-weighting on
cancel
screenshot 3d shot.png
state state.json
save-session s.json
load-session s.json
export-labels labels
size 640 480
quit
TXT
printf 'open a.nrrd\nwait\nscreenshot window w.png\n\n   \nquit\n' >"$out/view_script/short.txt"
echo "fuzz seeds: $(find "$out" -type f | wc -l) files in $out"
