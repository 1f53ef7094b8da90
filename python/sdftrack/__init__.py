"""sdftrack: track a vehicle through LiDAR scans while reconstructing its shape.

The tracker, the MCAP reader, the metrics and the batch runs of the ``sdftrack`` command, on
numpy arrays. The same inputs give the same bits as the command (``sdftrack track --json``);
errors raise :class:`SdftrackError` subclasses with the command's messages.

Example::

    import sdftrack

    tracker = sdftrack.Tracker()                 # the shipped model, preset "fast"
    for scan in sdftrack.read_log("t000.mcap"):
        if scan.index == 0:
            r = tracker.init(scan.points, scan.boxes["target"])
        else:
            r = tracker.step(scan.points)        # N x 3 float32, zero-copy
        print(r.frame, r.box, r.health)
    vertices, faces = tracker.shape_mesh()       # object frame, metres

Dataset-scale runs on Ray: :mod:`sdftrack.batch`.
"""

from ._native import (
    RESULT_FORMAT,
    SUMMARY_FORMAT,
    BatchError,
    FrameResult,
    Log,
    LogError,
    Metrics,
    ModelError,
    OutputError,
    Scan,
    SdftrackError,
    TrackError,
    Tracker,
    __version__,
    accuracy,
    center_distance,
    iou_3d,
    mesh_code,
    precision,
    quantize,
    read_log,
    read_manifest,
    robustness,
    success,
)

__all__ = [
    "RESULT_FORMAT",
    "SUMMARY_FORMAT",
    "BatchError",
    "FrameResult",
    "Log",
    "LogError",
    "Metrics",
    "ModelError",
    "OutputError",
    "Scan",
    "SdftrackError",
    "TrackError",
    "Tracker",
    "__version__",
    "accuracy",
    "center_distance",
    "iou_3d",
    "mesh_code",
    "precision",
    "quantize",
    "read_log",
    "read_manifest",
    "robustness",
    "success",
]
