"""Converts a pointcloudset parquet scan (columns x, y, z and i or intensity) to a KITTI
velodyne .bin (N x 4 little-endian float32: x, y, z, reflectance).

Used by `cargo xtask fetch-scans`; needs pyarrow (the xtask installs it into a venv under
target/). Usage: python3 parquet_to_kitti_bin.py IN.parquet OUT.bin
"""

import struct
import sys

import pyarrow.parquet as pq


def main() -> int:
    if len(sys.argv) != 3:
        print("usage: parquet_to_kitti_bin.py IN.parquet OUT.bin", file=sys.stderr)
        return 2
    src, dst = sys.argv[1], sys.argv[2]
    table = pq.read_table(src)
    names = set(table.column_names)
    for col in ("x", "y", "z"):
        if col not in names:
            print(f"{src}: no column {col!r} (columns: {sorted(names)})", file=sys.stderr)
            return 1
    refl = "i" if "i" in names else ("intensity" if "intensity" in names else None)
    cols = [table.column(c).to_pylist() for c in ("x", "y", "z")]
    r = table.column(refl).to_pylist() if refl else [0.0] * table.num_rows
    with open(dst + ".part", "wb") as f:
        pack = struct.Struct("<4f").pack
        for x, y, z, i in zip(cols[0], cols[1], cols[2], r):
            f.write(pack(x, y, z, i if i is not None else 0.0))
    import os

    os.replace(dst + ".part", dst)
    print(f"{dst}: {table.num_rows} points")
    return 0


if __name__ == "__main__":
    sys.exit(main())
