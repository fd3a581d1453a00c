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


def round_half_away(x):
    whole = np.trunc(x)
    fraction = x - whole
    return whole + (fraction >= 0.5) - (fraction <= -0.5)


def octahedral_as_kept(stored):
    """Version 2's octahedral (u, v) int8 pairs as kinvis keeps directions in memory: the unit
    vector rounded to 3 x int8, times 1/127; -128 in either is undefined, zero."""
    u = stored[..., 0].astype(np.float32)
    v = stored[..., 1].astype(np.float32)
    x, y = (u + v) * np.float32(0.5), (u - v) * np.float32(0.5)
    z = np.float32(127) - np.maximum(np.abs(u), np.abs(v))
    defined = (u != -128) & (v != -128)
    to_stored = np.where(defined, np.float32(127) / np.sqrt(x * x + y * y + z * z), np.float32(0))
    kept = np.stack([round_half_away(c * to_stored) for c in (x, y, z)], axis=-1)
    return kept.astype(np.float32) / np.float32(127)


def main(argv):
    if len(argv) != 7:
        fail("usage: read_brick.py STORE LEVEL BX BY BZ PREFIX")
    store, prefix = argv[1], argv[6]
    level, bx, by, bz = (int(v) for v in argv[2:6])
    with h5py.File(store, "r") as f:
        if text(f.attrs["format"]) != "kinvis-store":
            fail("format attribute is %r" % text(f.attrs["format"]))
        version = int(f.attrs["format_version"])
        if version not in (1, 2):
            fail("format_version is %d" % version)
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
        scalar = group["scalar"][window].astype(np.float32)
        if version >= 2 and text(f.attrs["scalar_type"]) == "f32":
            # uint16 over the brick's [scalar_min, scalar_max], in double, then float32
            low, high = np.float64(record["scalar_min"]), np.float64(record["scalar_max"])
            scalar = (low + scalar.astype(np.float64) * ((high - low) / 65535)).astype(np.float32)
        levels = np.float32(2047 if version >= 2 else 32767)
        direction = group["direction"][vectors]
        direction = (octahedral_as_kept(direction) if version >= 2
                     else direction.astype(np.float32) / np.float32(127))
        decoded = {
            "scalar": scalar,
            "gradient": group["gradient"][vectors].astype(np.float32) * (gradient_scale / levels),
            "curvature": group["curvature"][vectors].astype(np.float32)
            / np.float32(curvature_length),
            "direction": direction,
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
