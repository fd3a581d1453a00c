#!/usr/bin/python3
"""kinvis's TIFF stacks against tifffile (Debian python3-tifffile) and libtiff's tiffcp
(libtiff-tools): stacks written by those tools, in the layouts microscopes and Fiji produce
(ImageJ metadata, BigTIFF, tiles, strips, deflate and LZW compression, a folder of slices), must
preprocess to the store the same voxels give as a raw volume, with ImageJ's voxel size; damaged
or unsupported stacks must be refused with one line and exit code 3.
Usage: tiff_matches_tifffile.py KINVIS SCRATCH_FOLDER
"""
import os
import shutil
import subprocess
import sys

import numpy as np
import tifffile

from store_interop import info, preprocess_raw, run, store_differences


def blob(shape, dtype):
    """A smooth ball and a slab, scaled into dtype's range (indexed [z, y, x] as tifffile)."""
    z, y, x = np.meshgrid(*[np.linspace(-1, 1, n) for n in shape], indexing="ij")
    field = np.exp(-4 * ((x - 0.2) ** 2 + y ** 2 + (z + 0.1) ** 2)) + 0.5 * (np.abs(y + 0.5) < 0.15)
    if np.issubdtype(dtype, np.integer):
        low, high = np.iinfo(dtype).min, np.iinfo(dtype).max
        return (low + (field / field.max()) * (high - low) * 0.9).astype(dtype)
    return (field * 1000 - 100).astype(dtype)


def main():
    kinvis, scratch = sys.argv[1], sys.argv[2]
    shutil.rmtree(scratch, ignore_errors=True)
    os.makedirs(scratch)
    path = lambda name: os.path.join(scratch, name)
    failures = []

    cases = []  # (label, input path, [z, y, x] voxels, expected spacing x y z)
    u16 = blob((24, 20, 28), np.uint16)
    tifffile.imwrite(path("imagej.tif"), u16, imagej=True, resolution=(1 / 0.5, 1 / 0.25),
                     metadata={"spacing": 2.0, "unit": "um", "axes": "ZYX"})
    cases.append(("ImageJ u16", path("imagej.tif"), u16, (0.5, 0.25, 2.0)))
    subprocess.run(["tiffcp", "-c", "lzw", path("imagej.tif"), path("lzw.tif")], check=True)
    cases.append(("ImageJ u16 recompressed LZW by tiffcp", path("lzw.tif"), u16, (0.5, 0.25, 2.0)))
    f32 = blob((18, 33, 40), np.float32)
    tifffile.imwrite(path("tiled.tiff"), f32, tile=(16, 16), compression="zlib")
    cases.append(("f32 tiled deflate", path("tiled.tiff"), f32, (1, 1, 1)))
    i16 = blob((10, 21, 17), np.int16)
    tifffile.imwrite(path("big.tif"), i16, bigtiff=True, rowsperstrip=3, byteorder=">")
    cases.append(("i16 BigTIFF big-endian strips of 3 rows", path("big.tif"), i16, (1, 1, 1)))
    u8 = blob((12, 16, 15), np.uint8)
    os.makedirs(path("slices"))
    for z in range(u8.shape[0]):  # z1 ... z12: z2 sorts before z10
        tifffile.imwrite(path("slices/z%d.tif" % (z + 1)), u8[z])
    cases.append(("u8 folder of slices", path("slices"), u8, (1, 1, 1)))

    given = run([kinvis, "preprocess", path("tiled.tiff"), "-o", path("given.kvs"), "--force",
                 "--plain", "--spacing", "2", "2", "3"])
    if "voxel size" in given.stderr or info(kinvis, path("given.kvs"))["spacing"] != [2, 2, 3]:
        failures.append("--spacing: %s" % given.stderr)
    for label, source, voxels, spacing in cases:
        from_tiff, from_raw = path("tiff.kvs"), path("raw.kvs")
        done = run([kinvis, "preprocess", source, "-o", from_tiff, "--force", "--plain"])
        if (spacing == (1, 1, 1)) != ("gives no voxel size" in done.stderr):
            failures.append("%s: the note on the voxel size is wrong: %s" % (label, done.stderr))
        data = np.transpose(voxels)  # [x, y, z]
        preprocess_raw(kinvis, data, path("voxels.raw"), from_raw, spacing)
        level0 = info(kinvis, from_tiff)["levels"][0]
        if level0["bricks_stored"] == 0:
            failures.append("%s: the default transfer function shows nothing" % label)
        if level0["dims"] != list(data.shape) or not np.allclose(level0["spacing"], spacing, rtol=1e-6):
            failures.append("%s: dims %s spacing %s, expected %s %s" % (
                label, level0["dims"], level0["spacing"], list(data.shape), spacing))
        differences = store_differences(label, from_tiff, from_raw)
        failures += differences
        print("%s: %s %s: %s" % (label, list(data.shape), data.dtype.name,
                                 "equal" if not differences else "differs"))

    refused = []
    tifffile.imwrite(path("rgb.tif"), np.zeros((4, 5, 6, 3), np.uint8), photometric="rgb")
    refused.append(("colour", path("rgb.tif"), "3 samples per pixel"))
    tifffile.imwrite(path("hyper.tif"), np.zeros((3, 2, 5, 6), np.uint16), imagej=True,
                     metadata={"axes": "ZCYX"})
    refused.append(("hyperstack", path("hyper.tif"), "hyperstack of 2 channels"))
    os.makedirs(path("mixed"))
    tifffile.imwrite(path("mixed/a1.tif"), np.zeros((5, 6), np.uint8))
    tifffile.imwrite(path("mixed/a2.tif"), np.zeros((5, 7), np.uint8))
    refused.append(("slices of two sizes", path("mixed"), "a2.tif: the slice is 7 × 5 u8, the first 6 × 5 u8"))
    with open(path("imagej.tif"), "rb") as whole, open(path("cut.tif"), "wb") as cut:
        cut.write(whole.read()[: os.path.getsize(path("imagej.tif")) * 2 // 3])
    refused.append(("cut short", path("cut.tif"), "cut.tif"))
    with open(path("imagej.tif"), "rb") as whole:
        content = whole.read()
    assert content.count(b"images=24") == 1
    with open(path("images.tif"), "wb") as out:  # as ImageJ's own files over 4 GB look
        out.write(content.replace(b"images=24", b"images=99"))
    refused.append(("ImageJ's images beyond its pages", path("images.tif"),
                    "ImageJ's metadata says 99 images, the file has 24 pages"))
    os.makedirs(path("empty"))
    refused.append(("a folder without slices", path("empty"), "holds no .tif or .tiff slices"))
    for label, source, expected in refused:
        done = run([kinvis, "preprocess", source, "-o", path("refused.kvs"), "--force", "-q"], expect=3)
        lines = [line for line in done.stderr.splitlines() if line.strip()]
        if len(lines) != 1 or expected not in lines[0]:
            failures.append("%s: expected one line with %r, got %r" % (label, expected, done.stderr))
        print("%s: refused: %s" % (label, lines[-1] if lines else ""))

    for failure in failures:
        print("FAIL", failure)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
