#!/usr/bin/env python3
"""Reads one brick of a kinvis store with h5py alone and decodes it by the rules of
formats/STORE.md, so that tests/app/h5py_test.cpp can compare it with kinvis's StoreReader.

    read_brick.py STORE LEVEL BX BY BZ PREFIX

writes PREFIX.<field>.f32 (little-endian float32, x fastest, components innermost: the layout of
kinvis's BrickFields, curvature as k1,k2 pairs) and prints one JSON object describing what it
read. Exit 0 on success; 2 with a message on stderr when the store does not follow the spec.
"""
import json
import sys

import h5py
import hdf5plugin  # noqa: F401  registers the Blosc filter (id 32001) with HDF5
import numpy as np

BLOSC_FILTER = 32001
FIELDS = ("scalar", "gradient", "curvature", "direction", "opacity")


def text(value):
    return value.decode() if isinstance(value, bytes) else str(value)


def fail(message):
    print("read_brick.py: " + message, file=sys.stderr)
    sys.exit(2)


def main(argv):
    if len(argv) != 7:
        fail("usage: read_brick.py STORE LEVEL BX BY BZ PREFIX")
    store, prefix = argv[1], argv[6]
    level, bx, by, bz = (int(v) for v in argv[2:6])
    with h5py.File(store, "r") as f:
        if text(f.attrs["format"]) != "kinvis-store":
            fail("format attribute is %r" % text(f.attrs["format"]))
        if int(f.attrs["format_version"]) != 1:
            fail("format_version is %d" % int(f.attrs["format_version"]))
        b = int(f.attrs["brick_size"])
        group = f["levels/%d" % level]
        nbx, nby, nbz = (int(v) for v in group.attrs["bricks"])
        key = (bz * nby + by) * nbx + bx

        index = group["index"][:]
        if np.any(np.diff(index["key"].astype(np.int64)) <= 0):
            fail("the index is not sorted by key")
        rows = np.nonzero(index["key"] == key)[0]
        if len(rows) != 1:
            fail("brick (%d, %d, %d), key %d, has %d index rows" % (bx, by, bz, key, len(rows)))
        record = index[rows[0]]

        gradient_scale = np.float32(record["gradient_scale"])
        curvature_length = float(group.attrs["curvature_length"])
        window = (slice(bz * b, (bz + 1) * b), slice(by * b, (by + 1) * b),
                  slice(bx * b, (bx + 1) * b))
        vectors = window + (slice(None),)

        # Plain h5py slicing: HDF5 reads the one chunk and Blosc decompresses it.
        decoded = {
            "scalar": group["scalar"][window].astype(np.float32),
            "gradient": group["gradient"][vectors].astype(np.float32)
            * (gradient_scale / np.float32(32767)),
            "curvature": group["curvature"][vectors].astype(np.float32)
            / np.float32(curvature_length),
            "direction": group["direction"][vectors].astype(np.float32) / np.float32(127),
            "opacity": group["opacity"][window].astype(np.float32) / np.float32(255),
        }

        layout = {}
        for name in FIELDS:
            dataset = group[name]
            plist = dataset.id.get_create_plist()
            filters = [plist.get_filter(i)[0] for i in range(plist.get_nfilters())]
            layout[name] = {
                "dtype": dataset.dtype.str,
                "chunks": list(dataset.chunks or []),
                "filters": filters,
            }
            if BLOSC_FILTER not in filters:
                fail("%s is not Blosc-compressed (filters %r)" % (name, filters))

    for name in FIELDS:
        values = np.ascontiguousarray(decoded[name], dtype="<f4")
        values.tofile("%s.%s.f32" % (prefix, name))
    print(json.dumps({
        "brick_size": b,
        "key": int(key),
        "gradient_scale": float(gradient_scale),
        "curvature_length": curvature_length,
        "crc32": [int(v) for v in record["crc32"]],
        "layout": layout,
    }))


if __name__ == "__main__":
    main(sys.argv)
