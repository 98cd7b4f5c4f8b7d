#!/usr/bin/python3
"""Peers for the preprocessing benchmark, timed in the same run as lhvis (bench_preprocess).

Adapted from ../shared/peers/peer_preprocess.py: numpy.gradient (central differences), scipy.ndimage
Sobel and Gaussian derivatives (sigma 1, truncate 4), VTK's vtkImageGradient (central, threaded).
Prints one JSON object: seconds per operation (minimum over REPEATS runs).

usage: peer_preprocess.py VOLUME.raw NX NY NZ {uint8|uint16|int16|float32} [REPEATS]
"""
import json, sys, time
import numpy as np
from scipy import ndimage


def best(f, repeats):
    t = float("inf")
    for _ in range(repeats):
        s = time.perf_counter()
        f()
        t = min(t, time.perf_counter() - s)
    return t


path, nx, ny, nz, dt = sys.argv[1], *map(int, sys.argv[2:5]), sys.argv[5]
repeats = int(sys.argv[6]) if len(sys.argv) > 6 else 3
a = np.fromfile(path, dtype=np.dtype(dt).newbyteorder("<")).reshape(nz, ny, nx).astype(np.float32)
out = {}
out["numpy_gradient"] = best(lambda: np.gradient(a), repeats)
out["scipy_sobel"] = best(lambda: [ndimage.sobel(a, axis=i) for i in range(3)], repeats)
out["scipy_gaussian"] = best(
    lambda: [ndimage.gaussian_filter(a, 1.0, order=[int(i == j) for j in range(3)], truncate=4.0) for i in range(3)], repeats)
try:
    import vtk
    from vtk.util import numpy_support
    img = vtk.vtkImageData()
    img.SetDimensions(nx, ny, nz)
    img.GetPointData().SetScalars(numpy_support.numpy_to_vtk(a.ravel(), deep=True))

    def run():
        f = vtk.vtkImageGradient()
        f.SetDimensionality(3)
        f.SetInputData(img)
        f.Update()

    out["vtk_image_gradient"] = best(run, repeats)
    # Warm: the same filter re-executed, reusing its output buffer (like lhvis' existing buffer).
    warm = vtk.vtkImageGradient()
    warm.SetDimensionality(3)
    warm.SetInputData(img)
    warm.Update()

    def rerun():
        warm.Modified()
        warm.Update()

    out["vtk_image_gradient_warm"] = best(rerun, repeats)
except Exception as e:  # VTK missing: report, keep the others
    out["vtk_error"] = str(e)
print(json.dumps(out))
