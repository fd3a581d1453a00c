#!/usr/bin/python3
"""kinvis's NIfTI reader against nibabel, on the sample files nibabel ships (Debian's
python3-nibabel: scanners' orientations, big- and little-endian, NIfTI-1 and -2, gzip, series).

For each file, nibabel's own reading turned to RAS+ (nibabel.as_closest_canonical, the frame
kinvis reads NIfTI into) is written as a raw volume with nibabel's spacing (the affine's column
lengths) and origin (its offset); `kinvis preprocess` of the NIfTI file and of that raw volume
must give stores whose every brick is equal, whose geometry is nibabel's, and whose up axis is
+z (superior). Usage: nifti_matches_nibabel.py KINVIS SCRATCH_FOLDER
"""
import os
import sys

import nibabel
import numpy as np

from store_interop import info, preprocess_raw, run, store_differences

DATA = os.path.join(os.path.dirname(nibabel.__file__), "tests", "data")
# (file, volume of a series or None); anatomical.nii is big-endian LAS with qform and sform,
# example4d.nii.gz oblique by 9°, example_nifti2.nii.gz NIfTI-2, reoriented_anat_moved.nii
# big-endian float RAS, standard.nii.gz an sform alone.
CASES = [
    ("anatomical.nii", None),
    ("example4d.nii.gz", None),
    ("example4d.nii.gz", 1),
    ("example_nifti2.nii.gz", 1),
    ("functional.nii", 7),
    ("reoriented_anat_moved.nii", None),
    ("standard.nii.gz", None),
]


def main():
    kinvis, scratch = sys.argv[1], sys.argv[2]
    os.makedirs(scratch, exist_ok=True)
    failures = []
    for name, volume in CASES:
        label = name + ("" if volume is None else " volume %d" % volume)
        image = nibabel.as_closest_canonical(nibabel.load(os.path.join(DATA, name)))
        data = np.asanyarray(image.dataobj)
        if data.ndim == 4:
            data = data[..., 0 if volume is None else volume]
        spacing = np.linalg.norm(image.affine[:3, :3], axis=0)
        origin = image.affine[:3, 3]
        from_nifti = os.path.join(scratch, "nifti.kvs")
        from_raw = os.path.join(scratch, "raw.kvs")
        command = [kinvis, "preprocess", os.path.join(DATA, name), "-o", from_nifti, "--force", "-q"]
        if volume is not None:
            command += ["--volume-index", str(volume)]
        run(command)
        preprocess_raw(kinvis, data, os.path.join(scratch, "nibabel.raw"), from_raw, spacing, origin)
        described = info(kinvis, from_nifti)
        level0 = described["levels"][0]
        if level0["dims"] != list(data.shape):
            failures.append("%s: dims %s, nibabel %s" % (label, level0["dims"], list(data.shape)))
        if not np.allclose(level0["spacing"], spacing, rtol=1e-6, atol=0):
            failures.append("%s: spacing %s, nibabel %s" % (label, level0["spacing"], spacing))
        if not np.allclose(level0["origin"], origin, rtol=0, atol=1e-4):
            failures.append("%s: origin %s, nibabel %s" % (label, level0["origin"], origin))
        if described.get("up_axis") != "+z":
            failures.append("%s: up axis %r, not +z" % (label, described.get("up_axis")))
        failures += store_differences(label, from_nifti, from_raw)
        print("%s: %s %s, spacing %s, origin %s: %s" % (
            label, list(data.shape), data.dtype.name, np.round(spacing, 4).tolist(),
            np.round(origin, 4).tolist(), "equal" if not failures else "see below"))
    for failure in failures:
        print("FAIL", failure)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
