#!/usr/bin/env python3
"""The layering of kinvis's folders, checked on the includes themselves.

Each folder may include only itself and the folders before it in the data flow
(runtime/README.md): store or mesh -> bricks -> particles -> pixels. The libraries' link
graph enforces the same where a symbol is used; this catches an include upwards even where
only a header's inline code or a type is used.

    layering_test.py SOURCE_DIR          exit 0 when every include keeps to the layers
    layering_test.py SOURCE_DIR --self-test
                                         also checks that an include upwards is caught
"""
import pathlib
import re
import sys

# Folder -> the folders its files may include (besides itself). The longest matching folder
# is a file's own.
ALLOWED = {
    "base": [],
    "formats": ["base"],
    "preprocess": ["base", "formats"],
    "runtime/surface": ["base", "formats"],
    "runtime/bricks": ["base", "formats"],
    "runtime/particles": ["base", "formats", "runtime/surface", "runtime/bricks"],
    "runtime/render": ["base", "formats", "runtime/surface", "runtime/bricks",
                       "runtime/particles"],
    "runtime/render/gl": ["base", "formats", "runtime/surface", "runtime/bricks",
                          "runtime/particles", "runtime/render"],
    "runtime/view": ["base", "formats", "runtime/surface", "runtime/bricks",
                     "runtime/particles", "runtime/render", "runtime/render/gl"],
}
INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"', re.MULTILINE)


def folder_of(path):
    """The layer a repository path belongs to, or None for folders without rules."""
    best = None
    for folder in ALLOWED:
        if path == folder or path.startswith(folder + "/"):
            if best is None or len(folder) > len(best):
                best = folder
    return best


def violations(files):
    """(file, included) pairs that include upwards; files maps a path to its text."""
    found = []
    for path, text in sorted(files.items()):
        own = folder_of(path)
        if own is None:
            continue
        for included in INCLUDE.findall(text):
            target = folder_of(included)
            if target is None or target == own or target in ALLOWED[own]:
                continue
            found.append((path, included))
    return found


def main():
    root = pathlib.Path(sys.argv[1])
    files = {}
    for folder in ALLOWED:
        for source in sorted((root / folder).glob("*")):
            if source.suffix in (".h", ".cpp"):
                files[source.relative_to(root).as_posix()] = source.read_text()
    if len(files) < 50:
        print(f"layering: only {len(files)} sources found under {root}: wrong folder?")
        return 1
    if "--self-test" in sys.argv:
        planted = {"runtime/particles/planted.cpp": '#include "runtime/render/camera.h"\n',
                   "runtime/bricks/planted.h": '#include "runtime/surface/surface_mesh.h"\n',
                   "runtime/render/planted.cpp": '#include "runtime/render/gl/renderer.h"\n'}
        caught = violations(planted)
        if len(caught) != len(planted):
            print(f"layering self-test: caught {len(caught)} of {len(planted)} planted includes")
            return 1
    bad = violations(files)
    for path, included in bad:
        print(f"layering: {path} includes {included}, a later stage "
              f"(allowed: {', '.join(ALLOWED[folder_of(path)]) or 'none'})")
    print(f"layering: {len(files)} sources, {len(bad)} includes upwards")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
