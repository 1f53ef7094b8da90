"""A batch manifest on Ray: one tracklet per Ray task, the outputs of ``sdftrack batch``.

Each task runs :func:`sdftrack.batch_entry` on one manifest entry: the same Rust code as
``sdftrack batch``, so the result files (``NNNNN-NAME.json``, with ``mesh=True`` also
``NNNNN-NAME.ply``) are the same, bit for bit, apart from the recorded tracking time. Entries
whose result file is there already are skipped, so a run that was stopped resumes; a task
whose worker dies is retried (``max_retries``). The driver writes ``summary-ray.json`` (the
fields of ``sdftrack batch``'s ``summary-I-of-N.json``) and ``sdftrack eval --results OUTDIR``
scores the folder. See docs/batch.md.

From Python::

    import ray, sdftrack.batch
    ray.init()                                   # or ray.init(address="auto") on a cluster
    summary = sdftrack.batch.run("manifest.tsv", "out")

From a shell::

    python -m sdftrack.batch manifest.tsv -o out [--address auto] [--preset fast] [--mesh]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any, Callable, Dict, List, Optional

from . import _native

#: The keyword arguments that decide a batch's outputs (``sdftrack batch``'s flags; typed as
#: ``BatchSettings`` in the native module's stub).
SETTINGS = (
    "preset",
    "model",
    "mesh",
    "points_topic",
    "boxes_topic",
    "no_shape_loss",
    "no_chamfer",
    "no_regulariser",
    "adapt_frames",
)

#: The summary file the Ray driver writes into the output folder.
SUMMARY_NAME = "summary-ray.json"


def track_entry(entry: Dict[str, Any], outdir: str, entries: int, settings: Dict[str, Any]) -> Dict[str, Any]:
    """The work of one Ray task: tracks one entry and writes its outputs (or skips it).

    Errors of the input (a missing log, an unknown track, ...) come back as
    ``{"error": message, "kind": exception name}`` rather than as exceptions: they are not
    worth retrying, and the driver lists them in the summary as ``sdftrack batch`` does.
    """
    try:
        out = _native.batch_entry(entry, outdir, entries, threads=1, **settings)
    except _native.SdftrackError as e:
        return {"error": str(e), "kind": type(e).__name__}
    return dict(out)


def _progress(total: int, enabled: bool):
    """A tqdm bar when tqdm is there and wanted, else a plain line per finished task."""
    if enabled:
        try:
            from tqdm import tqdm

            return tqdm(total=total, desc="batch (ray)", unit="tracklet", file=sys.stderr)
        except ImportError:
            pass

    class Lines:
        def __init__(self) -> None:
            self.n = 0

        def update(self, k: int = 1) -> None:
            self.n += k
            if enabled:
                print(f"batch (ray): {self.n}/{total} done", file=sys.stderr)

        def close(self) -> None:
            pass

    return Lines()


def run(
    manifest: "str | os.PathLike[str]",
    outdir: "str | os.PathLike[str]",
    *,
    preset: str = "fast",
    model: "Optional[str | os.PathLike[str]]" = None,
    mesh: bool = False,
    points_topic: Optional[str] = None,
    boxes_topic: Optional[str] = None,
    no_shape_loss: bool = False,
    no_chamfer: bool = False,
    no_regulariser: bool = False,
    adapt_frames: Optional[int] = None,
    max_retries: int = 3,
    progress: bool = True,
    entry_fn: Callable[[Dict[str, Any], str, int, Dict[str, Any]], Dict[str, Any]] = track_entry,
) -> Dict[str, Any]:
    """Runs every unfinished entry of ``manifest`` as a Ray task; returns the summary.

    Starts a local Ray instance when none is initialised (call ``ray.init(address=...)`` first
    to use a cluster). The settings are ``sdftrack batch``'s flags. ``max_retries``: how often
    a task whose worker process dies is run again. ``entry_fn`` is what a task runs for an
    entry (default :func:`track_entry`; a wrapper may add logging). Raises
    :class:`sdftrack.BatchError` before any work when ``outdir`` holds result files of another
    manifest or other settings.
    """
    import ray

    started = time.monotonic()
    # Workers may start elsewhere than the driver: every path absolute.
    manifest = os.path.abspath(os.fspath(manifest))
    outdir = os.path.abspath(os.fspath(outdir))
    settings: Dict[str, Any] = dict(
        preset=preset,
        model=None if model is None else os.path.abspath(os.fspath(model)),
        mesh=mesh,
        points_topic=points_topic,
        boxes_topic=boxes_topic,
        no_shape_loss=no_shape_loss,
        no_chamfer=no_chamfer,
        no_regulariser=no_regulariser,
        adapt_frames=adapt_frames,
    )
    entries = _native.read_manifest(manifest)
    todo, complete = _native.batch_pending(manifest, outdir, (0, 1), **settings)
    for e in todo:
        e["log_path"] = os.path.abspath(e["log_path"])
    if not ray.is_initialized():
        ray.init()
    task = ray.remote(num_cpus=1, max_retries=max_retries)(entry_fn)
    pending = {task.remote(e, outdir, len(entries), settings): e for e in todo}
    bar = _progress(len(todo), progress)
    tracked = frames = 0
    tracking_seconds = 0.0
    failed: List[Dict[str, Any]] = []
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                e = pending.pop(ref)
                try:
                    out = ray.get(ref)
                except Exception as err:  # the task failed even after its retries
                    out = {"error": f"{type(err).__name__}: {err}", "kind": "RayError"}
                if "error" in out:
                    failed.append({"index": e["index"], "log": e["log"], "error": out["error"]})
                    print(f"batch (ray): {e['name']} failed: {out['error']}", file=sys.stderr)
                elif out["skipped"]:
                    complete += 1
                else:
                    tracked += 1
                    frames += int(out["frames"])
                    tracking_seconds += float(out["seconds"])
                    for w in out["warnings"]:
                        print(f"sdftrack: warning: {e['log_path']}: {w}", file=sys.stderr)
                bar.update(1)
    finally:
        bar.close()
    wall = time.monotonic() - started
    described = _native.batch_describe(**settings)
    summary = {
        "format": _native.SUMMARY_FORMAT,
        "driver": "sdftrack.batch (Ray)",
        "version": _native.__version__,
        "manifest": manifest,
        "shard": {"index": 0, "count": 1},
        "entries": len(entries),
        "already_complete": complete,
        "tracked": tracked,
        "failed": sorted(failed, key=lambda f: f["index"]),
        "frames": frames,
        "tracking_seconds": tracking_seconds,
        "wall_seconds": wall,
        "frames_per_second": frames / wall if wall > 0 else 0.0,
        "threads": int(ray.cluster_resources().get("CPU", 0)),
        "label": described["label"],
        "settings": described["settings"],
        "model_crc32": described["model_crc32"],
        "mesh": described["mesh"],
    }
    _native.write_summary(outdir, SUMMARY_NAME, json.dumps(summary))
    return summary


def main(argv: Optional[List[str]] = None) -> int:
    """``python -m sdftrack.batch``: the command line of :func:`run`."""
    p = argparse.ArgumentParser(
        prog="python -m sdftrack.batch",
        description="Track every tracklet of a manifest as Ray tasks (the outputs of sdftrack batch).",
    )
    p.add_argument("manifest", help="one tracklet per line: LOG, LOG<TAB>TRACK_ID or LOG<TAB>init=x,y,z,yaw,l,w,h")
    p.add_argument("-o", "--output", required=True, help="output folder (created if missing)")
    p.add_argument("--address", help="Ray cluster address (e.g. auto); default: start a local instance")
    p.add_argument("--num-cpus", type=int, help="CPUs of the local instance (default: all)")
    p.add_argument("--preset", default="fast", choices=["fast", "paper", "embedded"])
    p.add_argument("--model", help="a model file instead of the shipped one (f32 or int8)")
    p.add_argument("--mesh", action="store_true", help="also write NAME.ply, the final shape")
    p.add_argument("--points-topic")
    p.add_argument("--boxes-topic")
    p.add_argument("--no-shape-loss", action="store_true")
    p.add_argument("--no-chamfer", action="store_true")
    p.add_argument("--no-regulariser", action="store_true")
    p.add_argument("--adapt-frames", type=int)
    p.add_argument("--max-retries", type=int, default=3, help="retries of a task whose worker dies")
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(argv)
    import ray

    if ray.is_initialized():
        pass
    elif a.address:
        ray.init(address=a.address)
    else:
        ray.init(num_cpus=a.num_cpus)
    try:
        s = run(
            a.manifest,
            a.output,
            preset=a.preset,
            model=a.model,
            mesh=a.mesh,
            points_topic=a.points_topic,
            boxes_topic=a.boxes_topic,
            no_shape_loss=a.no_shape_loss,
            no_chamfer=a.no_chamfer,
            no_regulariser=a.no_regulariser,
            adapt_frames=a.adapt_frames,
            max_retries=a.max_retries,
            progress=not a.no_progress,
        )
    except _native.SdftrackError as e:
        print(f"sdftrack: error: {e}", file=sys.stderr)
        return 1
    print(
        f"batch (ray): {s['tracked']} tracked ({s['frames']} frames, {s['frames_per_second']:.1f} frames/s on "
        f"{s['threads']} CPUs), {s['already_complete']} already complete, {len(s['failed'])} failed; "
        f"wrote {os.path.join(a.output, SUMMARY_NAME)}",
        file=sys.stderr,
    )
    if s["failed"]:
        print(
            f"sdftrack: error: {len(s['failed'])} of {s['entries']} tracklets failed (listed in the summary); "
            "run the same command again to retry them",
            file=sys.stderr,
        )
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
