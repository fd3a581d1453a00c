"""What the benchmark scripts share: the machine they ran on, in one line for the tables; a digest
of a store's bricks; the time to read a file from start to end."""
import hashlib
import os
import platform
import time


def machine():
    model = "unknown CPU"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    return f"{os.cpu_count()} cores ({model}), {mem:.0f} GiB, Linux {platform.release()}"


def brick_digest(store):
    """SHA-256 over every level's (key, crc32[5]) rows, in order."""
    import h5py  # Debian python3-h5py

    digest = hashlib.sha256()
    with h5py.File(store, "r") as f:
        for level in range(int(f.attrs["level_count"])):
            index = f[f"levels/{level}/index"][...]
            digest.update(index["key"].tobytes())
            digest.update(index["crc32"].tobytes())
    return digest.hexdigest()[:16]


def sequential_read_seconds(path):
    start = time.perf_counter()
    with open(path, "rb", buffering=0) as f:
        while f.read(16 << 20):
            pass
    return time.perf_counter() - start
