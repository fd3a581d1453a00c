#!/usr/bin/env python3
"""Exits non-zero unless the ```python block of formats/STORE.md is the example script itself.

    python3 tests/formats/spec_example_matches.py formats/STORE.md tests/formats/store_example.py
"""
import sys


def main(spec_path, script_path):
    spec = open(spec_path, encoding="utf-8").read()
    script = open(script_path, encoding="utf-8").read()
    begin = spec.find("```python\n")
    if begin < 0:
        return f"{spec_path}: no ```python block"
    begin += len("```python\n")
    block = spec[begin:spec.index("```", begin)]
    if block != script:
        for number, (a, b) in enumerate(zip(block.splitlines(), script.splitlines()), 1):
            if a != b:
                return f"{spec_path} and {script_path} differ at line {number} of the example"
        return f"{spec_path} and {script_path} differ in length"
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))
