"""Per-tracklet Success of two rows of an `sdftrack eval` report.json: how many tracklets move
by more than a threshold between them (e.g. the f32 and the int8 decoder).

    python3 tests/py/compare_rows.py eval/report.json "full (fast)" "int8 model (fast)" [5]
"""
import json
import sys


def main() -> int:
    if len(sys.argv) < 4:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    path, a, b = sys.argv[1:4]
    threshold = float(sys.argv[4]) if len(sys.argv) > 4 else 5.0
    with open(path) as f:
        runs = json.load(f)["runs"]
    for row in (a, b):
        if row not in runs:
            print(f"{path}: no row {row!r}; rows: {', '.join(runs)}", file=sys.stderr)
            return 2
    sa = {t["name"]: t["success"] for t in runs[a]["per_tracklet"]}
    sb = {t["name"]: t["success"] for t in runs[b]["per_tracklet"]}
    common = sorted(set(sa) & set(sb))
    moved = [(n, sa[n], sb[n]) for n in common if abs(sa[n] - sb[n]) > threshold]
    print(f"{len(moved)} of {len(common)} tracklets differ by more than {threshold} Success points")
    for n, x, y in moved:
        print(f"  {n}: {x:.1f} vs {y:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
