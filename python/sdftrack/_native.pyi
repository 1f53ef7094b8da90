"""Type stubs of sdftrack's native module (re-exported by the ``sdftrack`` package)."""

import os
from typing import Dict, Iterator, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt
from typing_extensions import TypedDict, Unpack

__version__: str
RESULT_FORMAT: str
SUMMARY_FORMAT: str

#: A box as ``--init`` takes it: x, y, z, yaw, l, w, h (metres, radians).
Box = Tuple[float, float, float, float, float, float, float]
BoxLike = Sequence[float]
#: A model: None (the shipped f32 model), a path to an .sdfm file, or its bytes.
ModelLike = Union[None, str, "os.PathLike[str]", bytes]
Points = npt.ArrayLike
Mesh = Tuple[npt.NDArray[np.float32], npt.NDArray[np.uint32]]

class SdftrackError(Exception):
    """Base class of sdftrack's errors; the message is the one the sdftrack command prints."""

class LogError(SdftrackError):
    """An MCAP log that cannot be read (missing, truncated, corrupted, no scans, ...)."""

class ModelError(SdftrackError):
    """A model file (.sdfm) that cannot be loaded."""

class TrackError(SdftrackError):
    """A tracklet that cannot be tracked (no first box, a bad box, step before init)."""

class OutputError(SdftrackError):
    """An output path that may not be written (a folder, a link, an input, a missing folder)."""

class BatchError(SdftrackError):
    """A manifest, output folder or batch entry that cannot be processed."""

class FrameResult:
    """One tracked frame (what ``Tracker.init`` and ``Tracker.step`` return)."""

    @property
    def frame(self) -> int:
        """Frame index since ``init`` (0 for the first frame)."""
    @property
    def pose(self) -> Tuple[float, float, float, float]:
        """The estimated pose (x, y, z, yaw)."""
    @property
    def box(self) -> Box:
        """The estimated box (x, y, z, yaw, l, w, h); the size is the first frame's."""
    @property
    def points_used(self) -> int:
        """Points used (after crop, ground removal and subsampling)."""
    @property
    def points_in_crop(self) -> int:
        """Points in the crop before subsampling."""
    @property
    def invalid_points(self) -> int:
        """Non-finite input points dropped."""
    @property
    def sdf_loss(self) -> float:
        """Mean smooth-L1 SDF loss at the final pose."""
    @property
    def chamfer_loss(self) -> float:
        """Mean Chamfer loss (m^2) at the final pose."""
    @property
    def iterations(self) -> int:
        """Pose iterations run."""
    @property
    def shape_updated(self) -> bool:
        """Whether the shape code was updated in this frame."""
    @property
    def health(self) -> str:
        """"Ok", "FewPoints", "NoPoints", "Lost", "Unexplained", or "NonFinite"."""
    @property
    def code(self) -> npt.NDArray[np.float32]:
        """The shape code after this frame (64 float32)."""
    @property
    def object_points(self) -> npt.NDArray[np.float32]:
        """The points the tracker used (N x 3 float32, world frame)."""
    def json(self, track_id: str = "target", time_ns: int = 0) -> str:
        """The frame as the line ``sdftrack track --json`` writes for it (no newline)."""

class Tracker:
    """Tracks one object through scans while reconstructing its shape, as ``sdftrack track``.

    ``model``: None (the shipped model), a path to an .sdfm file or its bytes (f32, or int8
    from :func:`quantize` to track with the int8 decoder). ``preset``: "fast", "paper" or
    "embedded". The keyword switches are ``sdftrack track``'s ablation flags.
    """

    def __init__(
        self,
        model: ModelLike = None,
        preset: str = "fast",
        *,
        no_shape_loss: bool = False,
        no_chamfer: bool = False,
        no_regulariser: bool = False,
        adapt_frames: Optional[int] = None,
    ) -> None: ...
    def init(self, points: Points, box: BoxLike) -> FrameResult:
        """Starts (or restarts) the track with frame 0's scan (N x 3) and box."""
    def step(self, points: Points) -> FrameResult:
        """Tracks the next scan (N x 3 float32; zero-copy when C-contiguous float32)."""
    def shape_mesh(self, resolution: int = 64) -> Mesh:
        """The current shape: vertices (V x 3, object frame, metres) and faces (F x 3)."""
    @property
    def pose(self) -> Tuple[float, float, float, float]:
        """The current pose (x, y, z, yaw)."""
    @property
    def code(self) -> npt.NDArray[np.float32]:
        """The current shape code (64 float32)."""
    @property
    def size(self) -> Tuple[float, float, float]:
        """The box size fixed at the first frame (l, w, h)."""
    @property
    def model_scale(self) -> float:
        """Object-to-model scale of the track."""
    @property
    def history(self) -> npt.NDArray[np.float32]:
        """The history's points (object frame, metres), N x 3."""
    @property
    def frame_index(self) -> int:
        """Frames tracked since init."""
    @property
    def model_format(self) -> str:
        """"f32" or "int8"."""
    @property
    def model_crc32(self) -> int:
        """The CRC-32 of the model's blob."""
    @property
    def settings(self) -> str:
        """The tracker settings, as the output logs' metadata record them."""

class Scan:
    """One scan of a log."""

    @property
    def index(self) -> int:
        """Position in the log (0-based)."""
    @property
    def time_ns(self) -> int:
        """Log time (ns)."""
    @property
    def frame_id(self) -> str:
        """The frame the points are in."""
    @property
    def points(self) -> npt.NDArray[np.float32]:
        """The points (N x 3 float32)."""
    @property
    def boxes(self) -> Dict[str, Box]:
        """The boxes of this scan by track id."""

class Log:
    """A log read by :func:`read_log`: iterate it for its scans."""

    def __len__(self) -> int: ...
    def __iter__(self) -> Iterator[Scan]: ...
    def __next__(self) -> Scan: ...
    def __getitem__(self, i: int) -> Scan: ...
    @property
    def metadata(self) -> Dict[str, Dict[str, str]]:
        """The log's metadata records."""
    @property
    def true_surface(self) -> Optional[npt.NDArray[np.float32]]:
        """The true shape's surface samples (simulated logs only)."""

def read_log(
    path: Union[str, "os.PathLike[str]"],
    points_topic: Optional[str] = None,
    boxes_topic: Optional[str] = None,
    track_id: Optional[str] = None,
) -> Log:
    """Reads an MCAP log as ``sdftrack track`` does; iterate the result for its scans."""

def mesh_code(
    code: npt.ArrayLike,
    size: Tuple[float, float, float],
    model: ModelLike = None,
    resolution: int = 64,
) -> Mesh:
    """The surface of a shape code over a box of size (l, w, h), object frame, metres."""

def quantize(
    model: ModelLike = None,
    rounding: str = "gptq",
    out: Union[None, str, "os.PathLike[str]"] = None,
) -> bytes:
    """The int8 form of an f32 model, as ``sdftrack quantize`` makes it (written to ``out``)."""

def iou_3d(a: BoxLike, b: BoxLike) -> float:
    """The 3D IoU of two boxes rotated about z."""

def center_distance(a: BoxLike, b: BoxLike) -> float:
    """The distance (m) between two boxes' centres."""

def success(ious: Sequence[float]) -> float:
    """Success (x100) of a list of IoUs."""

def precision(distances: Sequence[float]) -> float:
    """Precision (x100) of a list of centre distances (m)."""

def accuracy(ious: Sequence[float]) -> float:
    """The mean IoU, in [0, 1]."""

def robustness(ious: Sequence[float]) -> float:
    """LiDAR_SOT's robustness of one tracklet, in [0, 1]."""

class Metrics:
    """Success, Precision, Accuracy and Robustness pooled over tracklets, as ``sdftrack eval``."""

    def __init__(self) -> None: ...
    def push(self, iou: float, distance: float) -> None:
        """One frame of the open tracklet."""
    def push_boxes(self, truth: BoxLike, predicted: BoxLike) -> Tuple[float, float]:
        """One frame from two boxes; returns (iou, distance)."""
    def end_tracklet(self) -> None:
        """Closes the open tracklet."""
    @property
    def success(self) -> float: ...
    @property
    def precision(self) -> float: ...
    @property
    def accuracy(self) -> float: ...
    @property
    def robustness(self) -> float: ...
    @property
    def frames(self) -> int: ...
    @property
    def tracklets(self) -> int: ...

Entry = Dict[str, Union[int, str]]

class BatchSettings(TypedDict, total=False):
    """The keyword arguments that decide a batch's outputs (``sdftrack batch``'s flags), which
    ``batch_pending``, ``batch_entry`` and ``batch_describe`` all take; each may be left out."""

    #: "fast" (the default), "paper" or "embedded".
    preset: str
    #: The model file (.sdfm); None (the default) for the shipped model.
    model: Union[None, str, "os.PathLike[str]"]
    #: Also write each tracklet's final shape as a .ply file (default False).
    mesh: bool
    #: Point-cloud topic (default None: the only point-cloud channel).
    points_topic: Optional[str]
    #: Box topic (default None: the only SceneUpdate channel with cubes).
    boxes_topic: Optional[str]
    #: The ablation switches (default False).
    no_shape_loss: bool
    no_chamfer: bool
    no_regulariser: bool
    #: Adapt the shape in the first N frames only (0: keep the initial shape; default None:
    #: the preset's).
    adapt_frames: Optional[int]

def read_manifest(path: Union[str, "os.PathLike[str]"]) -> List[Entry]:
    """The entries of a batch manifest, as ``sdftrack batch`` reads it."""

def batch_pending(
    manifest: Union[str, "os.PathLike[str]"],
    outdir: Union[str, "os.PathLike[str]"],
    shard: Tuple[int, int] = (0, 1),
    **settings: Unpack[BatchSettings],
) -> Tuple[List[Entry], int]:
    """The entries of a shard still to track, and how many are complete."""

def batch_entry(
    entry: Entry,
    outdir: Union[str, "os.PathLike[str]"],
    entries: int,
    threads: int = 1,
    **settings: Unpack[BatchSettings],
) -> Dict[str, object]:
    """Tracks one manifest entry and writes its outputs exactly as ``sdftrack batch`` does."""

def batch_describe(**settings: Unpack[BatchSettings]) -> Dict[str, object]:
    """What a batch's files record of its settings."""

def write_summary(outdir: Union[str, "os.PathLike[str]"], name: str, text: str) -> str:
    """Writes a summary file into ``outdir`` atomically; returns its path."""
