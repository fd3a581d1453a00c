#!/usr/bin/env python3
"""Reads one brick of a kinvis store (format version 3, 2 or 1) with h5py alone.

This is the example of formats/STORE.md ("Reading a brick from Python"), kept runnable:

    python3 tests/formats/store_example.py STORE.kvs [X Y Z]

It opens the store, finds the level-0 brick (in a partitioned store, version 3, in the partition
file that holds it) that holds the world position (X, Y, Z) (default:
the centre of the first stored brick), reads and decodes its five fields, checks the CRC-32
of every raw chunk against the index, checks that the brick's last sample planes equal its
stored neighbours' first ones, and prints the trilinear value of every field at the position.
It exits non-zero, with a message, when the store does not follow the specification.

Needs numpy, h5py and hdf5plugin (which registers the Blosc filter, id 32001, with HDF5).
"""
import json
import os
import sys
import zlib

import h5py
import hdf5plugin  # noqa: F401  (importing it registers the Blosc filter)
import numpy as np

FIELDS = ("scalar", "gradient", "curvature", "direction", "opacity")  # index order in "bytes"


def text(value):
    """Fixed-length string attributes come back from h5py as bytes."""
    return value.decode("utf-8") if isinstance(value, bytes) else str(value)


def open_store(path):
    store = h5py.File(path, "r")  # a killed writer's file needs h5py.File(path, "r", swmr=True)
    if text(store.attrs.get("format", b"")) != "kinvis-store":
        raise SystemExit(f"{path}: not a kinvis store")
    version = int(store.attrs["format_version"])
    if version not in (1, 2, 3):
        raise SystemExit(f"{path}: store format version {version}; this reader knows 1 to 3")
    if int(store.attrs["complete"]) != 1:
        raise SystemExit(f"{path}: incomplete store (its preprocessing was interrupted)")
    return store


def locate(level, brick_size, world):
    """Brick (bx, by, bz) and local sample coordinates (x, y, z) of a world position."""
    dims, bricks = level.attrs["dims"], level.attrs["bricks"]  # both x, y, z
    origin, spacing = level.attrs["origin"], level.attrs["spacing"]
    voxel = (np.asarray(world, dtype=np.float64) - origin) / spacing
    if np.any(voxel < 0) or np.any(voxel > dims - 1):
        raise SystemExit(f"world position {tuple(world)} is outside the level ({voxel} of {dims})")
    stride = brick_size - 1
    brick = np.minimum(np.floor(voxel / stride).astype(np.int64), bricks - 1)
    return brick, voxel - stride * brick  # local in [0, stride] on every axis


def brick_key(brick, bricks):
    return int((brick[2] * bricks[1] + brick[1]) * bricks[0] + brick[0])


def index_row(level, key):
    """The brick's row of the index, or None if the brick is empty (then checks the runs)."""
    keys = level["index"]["key"]  # sorted, unique
    row = int(np.searchsorted(keys, key))
    if row < len(keys) and keys[row] == key:
        return level["index"][row]
    empty = level["empty"][()]
    if not np.any((empty["first_key"] <= key) & (key < empty["first_key"] + empty["count"])):
        raise SystemExit(f"brick key {key} is neither stored nor in an empty run")
    return None


PARTITION_FILES = {}


def chunk_group(store, number, key):
    """The group whose datasets hold brick `key` of level `number`: the level's own, or in a
    partitioned store (version 3) that level's group in the partition file, beside the store,
    whose key range [first_key, end_key) holds the key."""
    if "partitions" not in store.attrs:
        return store[f"levels/{number}"]
    for index, partition in enumerate(json.loads(text(store.attrs["partitions"]))):
        if partition["level"] == number and partition["first_key"] <= key < partition["end_key"]:
            name = os.path.join(os.path.dirname(store.filename), partition["file"])
            if name not in PARTITION_FILES:
                PARTITION_FILES[name] = h5py.File(name, "r")
            part = PARTITION_FILES[name]
            if int(part.attrs["partition"]) != index or int(part.attrs["complete"]) != 1:
                raise SystemExit(f"{name}: not the store's complete partition {index}")
            return part[f"levels/{number}"]
    raise SystemExit(f"brick key {key} of level {number} is in none of the store's partitions")


def check_coverage(level):
    """Stored keys and empty runs together cover every brick of the level exactly once."""
    total = int(np.prod(level.attrs["bricks"]))
    covered = np.zeros(total, dtype=np.int64)
    keys = level["index"]["key"]
    if np.any(np.diff(keys.astype(np.int64)) <= 0):
        raise SystemExit("index keys are not strictly increasing")
    covered[keys.astype(np.int64)] += 1
    for run in level["empty"][()]:
        covered[int(run["first_key"]):int(run["first_key"] + run["count"])] += 1
    if not np.all(covered == 1):
        raise SystemExit(f"bricks covered {covered.min()}..{covered.max()} times, not once")


def chunk_slices(brick, brick_size):
    """Dataset slices (z, y, x) of a brick's chunk: it starts at element brick * brick_size."""
    return tuple(slice(int(b) * brick_size, (int(b) + 1) * brick_size)
                 for b in (brick[2], brick[1], brick[0]))


def check_crc(data, row, brick, brick_size):
    for number, name in enumerate(FIELDS):
        dataset = data[name]
        offset = tuple(int(b) * brick_size for b in (brick[2], brick[1], brick[0]))
        offset += (0,) * (dataset.ndim - 3)  # the component axis of vector fields
        filter_mask, chunk = dataset.id.read_direct_chunk(offset)
        if filter_mask != 0:
            raise SystemExit(f"{name}: filter mask {filter_mask}, expected 0 (Blosc applied)")
        if len(chunk) != row["bytes"][number]:
            raise SystemExit(f"{name}: chunk of {len(chunk)} bytes, index says {row['bytes'][number]}")
        if zlib.crc32(chunk) != row["crc32"][number]:
            raise SystemExit(f"{name}: CRC-32 {zlib.crc32(chunk):08x}, index says {row['crc32'][number]:08x}")


def octahedral(stored):
    """Version 2's directions: (u, v) int8 pairs; the line's orientation with z >= 0 is
    (x, y, z) = ((u + v) / 2, (u - v) / 2, 127 - max(|u|, |v|)), normalised. (-128, -128) means
    undefined (zero; so does -128 in either). kinvis then keeps it rounded to 3 x int8 / 127."""
    u = stored[..., 0].astype(np.float32)
    v = stored[..., 1].astype(np.float32)
    d = np.stack([(u + v) * np.float32(0.5), (u - v) * np.float32(0.5),
                  np.float32(127) - np.maximum(np.abs(u), np.abs(v))], axis=-1)
    undefined = (u == -128) | (v == -128)
    d[undefined] = 0
    norm = np.linalg.norm(d, axis=-1, keepdims=True)
    return d / np.where(norm > 0, norm, np.float32(1))


def decode_brick(level, data, row, brick, brick_size, version, float_scalar):
    """The five fields as float32 arrays indexed [z, y, x(, component)], decoded as kinvis's
    reader decodes them (float32 arithmetic throughout); `data` holds the chunks."""
    where = chunk_slices(brick, brick_size)
    levels = np.float32(2047 if version >= 2 else 32767)  # the gradient's stored range
    scale = np.float32(row["gradient_scale"]) / levels
    inverse_length = np.float32(1.0 / float(level.attrs["curvature_length"]))
    curvature = data["curvature"][where].astype(np.float32) * inverse_length
    scalar = data["scalar"][where].astype(np.float32)
    if version >= 2 and float_scalar:  # uint16 over [scalar_min, scalar_max], in double
        low, high = np.float64(row["scalar_min"]), np.float64(row["scalar_max"])
        scalar = (low + scalar.astype(np.float64) * ((high - low) / 65535)).astype(np.float32)
    direction = data["direction"][where]
    return {
        "scalar": scalar,
        "gradient": data["gradient"][where].astype(np.float32) * scale,
        "k1": curvature[..., 0],
        "k2": curvature[..., 1],
        "direction": (octahedral(direction) if version >= 2
                      else direction.astype(np.float32) / np.float32(127)),
        "opacity": data["opacity"][where].astype(np.float32) / np.float32(255),
    }


def float_bound(values):
    """STORE.md's bound on a version-2 float scalar, over the brick's range."""
    low, high = float(values.min()), float(values.max())
    return (high - low) * (1 / 131070 + 2 ** -20) + 2 ** -22 * max(abs(low), abs(high))


def check_shared_planes(store, level, fields, brick, brick_size, version, float_scalar):
    """A brick's last sample plane along an axis is its stored neighbour's first plane (for
    version 2's float scalars, within the two bricks' quantisation steps)."""
    bricks = level.attrs["bricks"]
    for axis in range(3):  # x, y, z
        neighbour = brick.copy()
        neighbour[axis] += 1
        if neighbour[axis] >= bricks[axis]:
            continue
        key = brick_key(neighbour, bricks)
        row = index_row(level, key)
        if row is None:
            continue
        other = decode_brick(level, chunk_group(store, 0, key), row, neighbour, brick_size,
                             version, float_scalar)["scalar"]
        array_axis = 2 - axis  # arrays are z, y, x
        last = np.take(fields["scalar"], brick_size - 1, axis=array_axis)
        first = np.take(other, 0, axis=array_axis)
        tolerance = 0.0
        if version >= 2 and float_scalar:  # each within its bound of the value they share
            tolerance = sum(float_bound(a) for a in (fields["scalar"], other))
        if not np.all(np.abs(last - first) <= tolerance):
            raise SystemExit(f"brick {tuple(brick)} and {tuple(neighbour)} differ on their shared plane")


def trilinear(values, local):
    """Trilinear interpolation in a brick array [z, y, x(, c)] at local (x, y, z)."""
    size = values.shape[0]
    corner = np.minimum(np.floor(local).astype(np.int64), size - 2)
    t = local - corner
    x, y, z = corner
    cell = values[z:z + 2, y:y + 2, x:x + 2].astype(np.float64)
    wx = np.array([1 - t[0], t[0]])
    wy = np.array([1 - t[1], t[1]])
    wz = np.array([1 - t[2], t[2]])
    weights = wz[:, None, None] * wy[None, :, None] * wx[None, None, :]
    return np.tensordot(weights, cell, axes=([0, 1, 2], [0, 1, 2]))


def main(argv):
    if len(argv) not in (2, 5):
        raise SystemExit("usage: store_example.py STORE.kvs [X Y Z]")
    store = open_store(argv[1])
    version = int(store.attrs["format_version"])
    float_scalar = text(store.attrs["scalar_type"]) == "f32"
    brick_size = int(store.attrs["brick_size"])
    level = store["levels/0"]
    for number in range(int(store.attrs["level_count"])):
        check_coverage(store[f"levels/{number}"])
    if len(argv) == 5:
        world = np.array([float(v) for v in argv[2:5]])
    else:  # the centre of the first stored brick
        first = level["index"][0]
        bricks = level.attrs["bricks"]
        key = int(first["key"])
        brick = np.array([key % bricks[0], key // bricks[0] % bricks[1], key // bricks[0] // bricks[1]])
        centre = np.minimum((brick_size - 1) * brick + (brick_size - 1) / 2, level.attrs["dims"] - 1)
        world = level.attrs["origin"] + level.attrs["spacing"] * centre

    brick, local = locate(level, brick_size, world)
    key = brick_key(brick, level.attrs["bricks"])
    row = index_row(level, key)
    print(f"world {tuple(world)} -> level 0 brick {tuple(int(b) for b in brick)} (key {key}), "
          f"local sample {tuple(local)}")
    if row is None:
        print("the brick is empty: opacity 0 everywhere in it, nothing stored")
        return 0
    data = chunk_group(store, 0, key)
    check_crc(data, row, brick, brick_size)
    fields = decode_brick(level, data, row, brick, brick_size, version, float_scalar)
    exact = version == 1 or not float_scalar  # level 0 then stores the source values exactly
    low, high = fields["scalar"].min(), fields["scalar"].max()
    if not (low == row["scalar_min"] and (high == row["scalar_max"] or not exact and
                                          abs(high - row["scalar_max"]) <= float_bound(fields["scalar"]))):
        raise SystemExit("scalar_min/scalar_max do not match the brick's level-0 values")
    if fields["opacity"].max() != np.float32(row["opacity_max"]):
        raise SystemExit("opacity_max does not match the brick")
    check_shared_planes(store, level, fields, brick, brick_size, version, float_scalar)

    # Directions are a line field (d and -d are the same), so take the nearest sample's.
    nearest = np.minimum(np.round(local).astype(np.int64), brick_size - 1)
    direction = fields["direction"][nearest[2], nearest[1], nearest[0]]
    defined = np.any(fields["direction"] != 0, axis=-1)
    print(f"CRC-32 of all five chunks ok; gradient_scale {row['gradient_scale']}")
    print(f"scalar    {trilinear(fields['scalar'], local):.6g}")
    print(f"gradient  {trilinear(fields['gradient'], local)}")
    print(f"k1, k2    {trilinear(fields['k1'], local):.6g}, {trilinear(fields['k2'], local):.6g}")
    print(f"direction {direction} at the nearest sample (defined at {defined.sum()} of"
          f" {defined.size} samples; zero = undefined, or not kept: --derived-fields)")
    print(f"opacity   {trilinear(fields['opacity'], local):.6g}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
