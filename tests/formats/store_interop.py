"""What the readers' interoperability tests share (nifti_matches_nibabel.py,
tiff_matches_tifffile.py): running kinvis, and comparing the store kinvis makes of a foreign
file with the one it makes of the same voxels as a raw volume."""
import json
import subprocess
import sys

import h5py
import hdf5plugin  # noqa: F401  (the Blosc filter the stores' chunks use)

KINVIS_TYPES = {"uint8": "u8", "int8": "i8", "uint16": "u16", "int16": "i16",
                "uint32": "u32", "int32": "i32", "float32": "f32", "float64": "f64"}


def run(args, expect=0):
    done = subprocess.run(args, capture_output=True, text=True)
    if done.returncode != expect:
        sys.exit("exit %d, not %d: %s\n%s" % (done.returncode, expect, " ".join(args), done.stderr))
    return done


def level_datasets(path):
    found = {}
    with h5py.File(path, "r") as f:
        f["levels"].visititems(
            lambda name, item: found.__setitem__(name, item[()]) if isinstance(item, h5py.Dataset) else None)
    return found


def preprocess_raw(kinvis, data, raw_path, store, spacing, origin=(0, 0, 0)):
    """`data` (a numpy array indexed [x, y, z]) preprocessed as a raw volume."""
    with open(raw_path, "wb") as out:
        out.write(data.astype(data.dtype.newbyteorder("<")).tobytes(order="F"))  # x fastest
    run([kinvis, "preprocess", raw_path, "-o", store, "--force", "-q",
         "--dims", *[str(n) for n in data.shape], "--type", KINVIS_TYPES[data.dtype.name],
         "--spacing", *[repr(float(s)) for s in spacing],
         "--origin", *[repr(float(o)) for o in origin]])


def info(kinvis, store):
    return json.loads(run([kinvis, "info", store, "--json"]).stdout)


def store_differences(label, a, b):
    """What differs between the bricks of stores a and b (an empty list when they are equal)."""
    first, second = level_datasets(a), level_datasets(b)
    if sorted(first) != sorted(second):
        return ["%s: datasets %s against %s" % (label, sorted(first), sorted(second))]
    return ["%s: %s differs" % (label, key) for key in sorted(first)
            if first[key].shape != second[key].shape or first[key].tobytes() != second[key].tobytes()]
