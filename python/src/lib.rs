//! `sdftrack._native`: the Python bindings (re-exported by the `sdftrack` package).
//!
//! Everything here wraps the code the `sdftrack` command runs: the core's tracker fed the way
//! `sdftrack::pipeline` feeds it, the MCAP reader of `sdftrack::log`, the per-frame JSON of
//! `sdftrack::results`, the meshing of `sdftrack::shape_eval`, the int8 quantiser and the batch
//! runs of `sdftrack::batch`. The same inputs give the same bits as the command; errors raise
//! the exceptions below with the command's messages.

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};
use sdftrack::batch::{self, BatchModel, Entry, Preset, Settings, Shard, TrackerFlags};
use sdftrack::log::{LogError as RustLogError, ReadOptions, Scan as LogScan, Tracklet};
use sdftrack::model_io::{
    blob_crc, parse_any_model, parse_model, read_model_file, AnyModel, ModelFileError,
    DEFAULT_MODEL,
};
use sdftrack::pipeline::{check_box, TrackError as PipelineTrackError, TrackedFrame};
use sdftrack::results::frame_record;
use sdftrack::shape_eval::decoder_mesh;
use sdftrack_core::geometry::{model_scale, BoundingBox, Pose};
use sdftrack_core::metrics::{self, Accuracy, Robustness, SuccessPrecision, TrackingMetrics};
use sdftrack_core::model::{
    DefaultMlp, DefaultQMlp, DeviceMlp, DeviceQMlp, SdfDecoder, DEFAULT_LATENT,
};
use sdftrack_core::track::{DefaultEngine, FrameResult as CoreResult, TrackerConfig};
use std::path::PathBuf;
use std::sync::Mutex;

create_exception!(
    _native,
    SdftrackError,
    PyException,
    "Base class of sdftrack's errors; the message is the one the sdftrack command prints."
);
create_exception!(
    _native,
    LogError,
    SdftrackError,
    "An MCAP log that cannot be read (missing, truncated, corrupted, no scans, ...)."
);
create_exception!(
    _native,
    ModelError,
    SdftrackError,
    "A model file (.sdfm) that cannot be loaded."
);
create_exception!(
    _native,
    TrackError,
    SdftrackError,
    "A tracklet that cannot be tracked (no first box, a bad box, step before init)."
);
create_exception!(
    _native,
    OutputError,
    SdftrackError,
    "An output path that may not be written (a folder, a link, an input, a missing folder)."
);
create_exception!(
    _native,
    BatchError,
    SdftrackError,
    "A manifest, output folder or batch entry that cannot be processed."
);

/// The exception for an error of the command's library, with the command's message.
fn py_err(e: anyhow::Error) -> PyErr {
    let msg = format!("{e:#}");
    if e.downcast_ref::<RustLogError>().is_some() {
        LogError::new_err(msg)
    } else if e.downcast_ref::<ModelFileError>().is_some() {
        ModelError::new_err(msg)
    } else if e.downcast_ref::<PipelineTrackError>().is_some() {
        TrackError::new_err(msg)
    } else {
        BatchError::new_err(msg)
    }
}

/// The `#[pymethods]` block of a class whose plain getters each return the field
/// (`fields of (path)`), or the result of the method (`methods of (path)`), of the same name on
/// `self.path`: the methods in the first braces, then those getters (with their doc comments),
/// then the methods in the last braces.
macro_rules! pymethods_with_getters {
    (
        $class:ident { $($before:tt)* }
        $kind:ident of $path:tt { $( $(#[$doc:meta])* $name:ident: $ty:ty, )* }
        { $($after:tt)* }
    ) => {
        #[pymethods]
        impl $class {
            $($before)*
            $(
                $(#[$doc])*
                #[getter]
                fn $name(&self) -> $ty {
                    pymethods_with_getters!(@get $kind self $path $name)
                }
            )*
            $($after)*
        }
    };
    (@get fields $self:tt ($($path:ident).+) $name:ident) => { $self.$($path).+.$name };
    (@get methods $self:tt ($($path:ident).+) $name:ident) => { $self.$($path).+.$name() };
}

// ---------------------------------------------------------------------------------------------
// Models

/// Parsed models live for the process: the trackers borrow them. Each distinct blob is parsed
/// once (a handful of models per process at most), so nothing grows with the trackers made.
static MODELS: Mutex<Vec<(Vec<u8>, &'static AnyModel)>> = Mutex::new(Vec::new());

/// A model, once per distinct blob, with its CRC-32.
#[derive(Debug, Clone, Copy)]
struct ModelRef {
    model: &'static AnyModel,
    crc: u32,
}

fn intern(
    bytes: &[u8],
    parse: impl FnOnce(&[u8]) -> Result<AnyModel, PyErr>,
) -> PyResult<ModelRef> {
    let crc = blob_crc(bytes);
    let mut models = MODELS
        .lock()
        .map_err(|_| SdftrackError::new_err("the model registry was poisoned by a panic"))?;
    if let Some((_, m)) = models.iter().find(|(b, _)| b.as_slice() == bytes) {
        return Ok(ModelRef { model: m, crc });
    }
    let parsed: &'static AnyModel = Box::leak(Box::new(parse(bytes)?));
    models.push((bytes.to_vec(), parsed));
    Ok(ModelRef { model: parsed, crc })
}

/// `model=`: None (the shipped f32 model), a path (str or os.PathLike), or a blob (bytes).
fn model_arg(model: Option<&Bound<'_, PyAny>>) -> PyResult<ModelRef> {
    let any =
        |b: &[u8]| parse_any_model(b).map_err(|e| ModelError::new_err(format!("model bytes: {e}")));
    match model {
        None => intern(DEFAULT_MODEL, any),
        Some(m) if m.is_none() => intern(DEFAULT_MODEL, any),
        Some(m) => {
            if let Ok(b) = m.cast::<PyBytes>() {
                return intern(b.as_bytes(), any);
            }
            let path: PathBuf = m.extract().map_err(|_| {
                PyTypeError::new_err("model must be None, a path (str or os.PathLike) or bytes")
            })?;
            let (_, bytes) = read_model_file(&path, parse_any_model)
                .map_err(|e| ModelError::new_err(e.to_string()))?;
            intern(&bytes, |b| {
                parse_any_model(b)
                    .map_err(|e| ModelError::new_err(format!("model file {}: {e}", path.display())))
            })
        }
    }
}

fn flags(
    preset: &str,
    no_shape_loss: bool,
    no_chamfer: bool,
    no_regulariser: bool,
    adapt_frames: Option<u32>,
) -> PyResult<TrackerFlags> {
    Ok(TrackerFlags {
        preset: Preset::parse(preset).map_err(PyValueError::new_err)?,
        no_shape_loss,
        no_chamfer,
        no_regulariser,
        adapt_frames,
    })
}

// ---------------------------------------------------------------------------------------------
// Arrays

/// An N x 3 float32 array (zero-copy when it is C-contiguous float32; anything else numpy can
/// convert is converted, which rounds float64 to float32 as the MCAP logs hold them).
fn points_arg<'py>(obj: &Bound<'py, PyAny>) -> PyResult<PyReadonlyArray2<'py, f32>> {
    let arr: PyReadonlyArray2<'py, f32> = match obj.extract::<PyReadonlyArray2<'py, f32>>() {
        Ok(a) if a.is_c_contiguous() => a,
        _ => {
            let np = obj.py().import("numpy")?;
            let converted = np
                .getattr("ascontiguousarray")?
                .call((obj, np.getattr("float32")?), None)
                .map_err(|e| {
                    PyValueError::new_err(format!("points: not an N x 3 array of numbers ({e})"))
                })?;
            converted
                .extract::<PyReadonlyArray2<'py, f32>>()
                .map_err(|_| {
                    let shape = converted
                        .getattr("shape")
                        .map(|s| s.to_string())
                        .unwrap_or_else(|_| "?".into());
                    PyValueError::new_err(format!(
                        "points must be an N x 3 array, got shape {shape}"
                    ))
                })?
        }
    };
    if arr.shape()[1] != 3 {
        return Err(PyValueError::new_err(format!(
            "points must be an N x 3 array (x, y, z), got shape ({}, {}); take the first three columns with points[:, :3]",
            arr.shape()[0],
            arr.shape()[1]
        )));
    }
    Ok(arr)
}

/// The rows of a checked N x 3 array, without a copy.
fn rows<'a>(arr: &'a PyReadonlyArray2<'_, f32>) -> PyResult<&'a [[f32; 3]]> {
    let flat = arr
        .as_slice()
        .map_err(|e| PyValueError::new_err(format!("points: {e}")))?;
    let (rows, rest) = flat.as_chunks::<3>();
    if !rest.is_empty() {
        return Err(PyValueError::new_err("points must be an N x 3 array"));
    }
    Ok(rows)
}

fn points_array<'py>(py: Python<'py>, pts: &[[f32; 3]]) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_slice(py, pts.as_flattened())
        .reshape([pts.len(), 3])?
        .into_any())
}

/// A box as `--init` takes it: seven numbers x, y, z, yaw, l, w, h.
fn box_arg(obj: &Bound<'_, PyAny>) -> PyResult<BoundingBox> {
    let v: Vec<f32> = obj.extract().map_err(|_| {
        PyTypeError::new_err("a box is a sequence of 7 numbers: x, y, z, yaw, l, w, h")
    })?;
    let [x, y, z, yaw, l, w, h] = v[..] else {
        return Err(PyValueError::new_err(format!(
            "a box is 7 values x, y, z, yaw, l, w, h, got {}",
            v.len()
        )));
    };
    Ok(BoundingBox::new(Pose::new(x, y, z, yaw), l, w, h))
}

fn box_tuple(b: &BoundingBox) -> (f32, f32, f32, f32, f32, f32, f32) {
    (b.pose.x, b.pose.y, b.pose.z, b.pose.yaw, b.l, b.w, b.h)
}

fn code_arg(obj: &Bound<'_, PyAny>) -> PyResult<[f32; DEFAULT_LATENT]> {
    let v: Vec<f32> = match obj.extract::<PyReadonlyArray1<'_, f32>>() {
        Ok(a) => a.as_array().to_vec(),
        Err(_) => obj
            .extract()
            .map_err(|_| PyTypeError::new_err("code must be a sequence of numbers"))?,
    };
    let n = v.len();
    v.try_into().map_err(|_| {
        PyValueError::new_err(format!("code must have {DEFAULT_LATENT} values, got {n}"))
    })
}

// ---------------------------------------------------------------------------------------------
// Meshes

type MeshArrays<'py> = (Bound<'py, PyAny>, Bound<'py, PyAny>);

/// The zero level set of `code` over the box `size` (l, w, h), in the object frame in metres:
/// the meshing of `sdftrack track`'s shape messages and of `eval`'s shape scores.
fn mesh_of<'py, D>(
    py: Python<'py>,
    model: &D,
    code: &[f32; DEFAULT_LATENT],
    size: [f32; 3],
    resolution: usize,
) -> PyResult<MeshArrays<'py>>
where
    D: SdfDecoder<DEFAULT_LATENT> + Sync,
    D::Prepared: Sync,
{
    let scale = model_scale(size[0], size[1], size[2]);
    let half = size.map(|v| 0.5 * v * scale);
    let mesh = py
        .detach(|| decoder_mesh(model, code, half, resolution))
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let s = 1.0 / scale;
    let vertices: Vec<[f32; 3]> = mesh.vertices.iter().map(|v| v.map(|c| c * s)).collect();
    let faces = PyArray1::from_slice(py, mesh.triangles.as_flattened())
        .reshape([mesh.triangles.len(), 3])?
        .into_any();
    Ok((points_array(py, &vertices)?, faces))
}

fn mesh_any<'py>(
    py: Python<'py>,
    model: &AnyModel,
    code: &[f32; DEFAULT_LATENT],
    size: [f32; 3],
    resolution: usize,
) -> PyResult<MeshArrays<'py>> {
    match model {
        AnyModel::F32(m) => mesh_of(py, &**m, code, size, resolution),
        AnyModel::Int8(q) => mesh_of(py, &**q, code, size, resolution),
        AnyModel::DeviceF32(m) => mesh_of(py, &**m, code, size, resolution),
        AnyModel::DeviceInt8(q) => mesh_of(py, &**q, code, size, resolution),
    }
}

/// mesh_code(code, size, model=None, resolution=64) -> (vertices, faces)
///
/// The surface of a shape code (e.g. a batch result's `final_code`) over a box of size
/// (l, w, h): vertices (V x 3 float32, object frame, metres) and faces (F x 3 uint32,
/// counter-clockwise seen from outside). At resolution 64 this is the mesh `sdftrack eval`
/// scores and `sdftrack batch --mesh` writes.
#[pyfunction]
#[pyo3(signature = (code, size, model=None, resolution=64))]
fn mesh_code<'py>(
    py: Python<'py>,
    code: &Bound<'py, PyAny>,
    size: (f32, f32, f32),
    model: Option<&Bound<'py, PyAny>>,
    resolution: usize,
) -> PyResult<MeshArrays<'py>> {
    let code = code_arg(code)?;
    let size = [size.0, size.1, size.2];
    check_box(&BoundingBox::new(
        Pose::default(),
        size[0],
        size[1],
        size[2],
    ))
    .map_err(|e| PyValueError::new_err(format!("size: {e}")))?;
    let m = model_arg(model)?;
    mesh_any(py, m.model, &code, size, resolution)
}

// ---------------------------------------------------------------------------------------------
// The tracker

/// One tracked frame (what `Tracker.init` and `Tracker.step` return).
#[pyclass(module = "sdftrack._native", frozen)]
#[derive(Debug)]
struct FrameResult {
    frame: usize,
    tracked: TrackedFrame,
}

pymethods_with_getters! {
    FrameResult {
        /// Frame index since `init` (0 for the first frame).
        #[getter]
        fn frame(&self) -> usize {
            self.frame
        }
        /// The estimated pose (x, y, z, yaw).
        #[getter]
        fn pose(&self) -> (f32, f32, f32, f32) {
            let p = self.tracked.result.pose;
            (p.x, p.y, p.z, p.yaw)
        }
        /// The estimated box (x, y, z, yaw, l, w, h); the size is the first frame's.
        #[getter(r#box)]
        fn bbox(&self) -> (f32, f32, f32, f32, f32, f32, f32) {
            box_tuple(&self.tracked.result.bbox)
        }
    }
    fields of (tracked.result) {
        /// Points used (after crop, ground removal and subsampling).
        points_used: u16,
        /// Points in the crop before subsampling.
        points_in_crop: u32,
        /// Non-finite input points dropped.
        invalid_points: u32,
        /// Mean smooth-L1 SDF loss at the final pose.
        sdf_loss: f32,
        /// Mean Chamfer loss (m^2) at the final pose.
        chamfer_loss: f32,
        /// Pose iterations run.
        iterations: u16,
        /// Whether the shape code was updated in this frame.
        shape_updated: bool,
    }
    {
        /// "Ok", "FewPoints", "NoPoints", "Lost", "Unexplained", or "NonFinite" (a result with non-finite values).
        #[getter]
        fn health(&self) -> String {
            if self.tracked.non_finite().is_empty() {
                format!("{:?}", self.tracked.result.health)
            } else {
                "NonFinite".into()
            }
        }
        /// The shape code after this frame (64 float32).
        #[getter]
        fn code<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
            PyArray1::from_slice(py, &self.tracked.code)
        }
        /// The points the tracker used (N x 3 float32, world frame).
        #[getter]
        fn object_points<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
            points_array(py, &self.tracked.object_points)
        }

        /// json(track_id="target", time_ns=0) -> str
        ///
        /// The frame as the line `sdftrack track --json` writes for it (compact JSON, no newline).
        #[pyo3(signature = (track_id="target", time_ns=0))]
        fn json(&self, track_id: &str, time_ns: u64) -> String {
            let mut f = self.tracked.clone();
            f.time_ns = time_ns;
            frame_record(track_id, self.frame, &f).to_string()
        }

        fn __repr__(&self) -> String {
            let p = self.tracked.result.pose;
            format!(
                "FrameResult(frame={}, pose=({}, {}, {}, {}), health={:?}, points_used={})",
                self.frame,
                p.x,
                p.y,
                p.z,
                p.yaw,
                self.health(),
                self.tracked.result.points_used
            )
        }
    }
}

/// The core's tracker with the default capacities (512 points a frame, 4096 history voxels),
/// on the f32 or the int8 decoder.
enum Inner {
    F32(Box<DefaultEngine<'static, DefaultMlp>>),
    Int8(Box<DefaultEngine<'static, DefaultQMlp>>),
    DeviceF32(Box<DefaultEngine<'static, DeviceMlp>>),
    DeviceInt8(Box<DefaultEngine<'static, DeviceQMlp>>),
}

macro_rules! with_tracker {
    ($inner:expr, $t:ident => $body:expr) => {
        match $inner {
            Inner::F32($t) => $body,
            Inner::Int8($t) => $body,
            Inner::DeviceF32($t) => $body,
            Inner::DeviceInt8($t) => $body,
        }
    };
}

/// Tracker(model=None, preset="fast", *, no_shape_loss=False, no_chamfer=False,
///         no_regulariser=False, adapt_frames=None)
///
/// Tracks one object through a sequence of scans while reconstructing its shape, as
/// `sdftrack track` does. `model`: None (the shipped model), a path to an .sdfm file or its
/// bytes (f32, or int8 from `quantize` to track with the int8 decoder). `preset`: "fast",
/// "paper" or "embedded". The keyword switches are `sdftrack track`'s ablation flags.
#[pyclass(module = "sdftrack._native")]
struct Tracker {
    inner: Inner,
    model: ModelRef,
    started: bool,
    frame: usize,
    config: TrackerConfig,
}

impl std::fmt::Debug for Tracker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tracker")
            .field("frame", &self.frame)
            .finish()
    }
}

impl Tracker {
    fn result(&self, r: CoreResult) -> FrameResult {
        let (code, object_points) =
            with_tracker!(&self.inner, t => (t.code().to_vec(), t.object_points().to_vec()));
        FrameResult {
            frame: self.frame,
            tracked: TrackedFrame {
                time_ns: 0,
                result: r,
                object_points,
                code,
            },
        }
    }
}

#[pymethods]
impl Tracker {
    #[new]
    #[pyo3(signature = (model=None, preset="fast", *, no_shape_loss=false, no_chamfer=false, no_regulariser=false, adapt_frames=None))]
    fn new(
        model: Option<&Bound<'_, PyAny>>,
        preset: &str,
        no_shape_loss: bool,
        no_chamfer: bool,
        no_regulariser: bool,
        adapt_frames: Option<u32>,
    ) -> PyResult<Self> {
        let config = flags(
            preset,
            no_shape_loss,
            no_chamfer,
            no_regulariser,
            adapt_frames,
        )?
        .config();
        let m = model_arg(model)?;
        let inner = match m.model {
            AnyModel::F32(f) => Inner::F32(Box::new(DefaultEngine::new(&**f, config))),
            AnyModel::Int8(q) => Inner::Int8(Box::new(DefaultEngine::new(&**q, config))),
            AnyModel::DeviceF32(f) => Inner::DeviceF32(Box::new(DefaultEngine::new(&**f, config))),
            AnyModel::DeviceInt8(q) => {
                Inner::DeviceInt8(Box::new(DefaultEngine::new(&**q, config)))
            }
        };
        Ok(Self {
            inner,
            model: m,
            started: false,
            frame: 0,
            config,
        })
    }

    /// init(points, box) -> FrameResult
    ///
    /// Starts (or restarts) the track: frame 0 with its box (x, y, z, yaw, l, w, h, as
    /// `--init` takes it) and its scan (N x 3). Fits the first shape code.
    fn init(
        &mut self,
        py: Python<'_>,
        points: &Bound<'_, PyAny>,
        r#box: &Bound<'_, PyAny>,
    ) -> PyResult<FrameResult> {
        let b = box_arg(r#box)?;
        check_box(&b).map_err(|why| {
            TrackError::new_err(PipelineTrackError::BadFirstBox("init".into(), why).to_string())
        })?;
        let arr = points_arg(points)?;
        let pts = rows(&arr)?;
        let inner = &mut self.inner;
        let r = py.detach(|| with_tracker!(inner, t => t.init(&b, pts)));
        self.started = true;
        self.frame = 0;
        Ok(self.result(r))
    }

    /// step(points) -> FrameResult
    ///
    /// Tracks the next scan (N x 3 float32; zero-copy when C-contiguous float32).
    fn step(&mut self, py: Python<'_>, points: &Bound<'_, PyAny>) -> PyResult<FrameResult> {
        if !self.started {
            return Err(TrackError::new_err(
                "step before init: start the track with init(points, box)",
            ));
        }
        let arr = points_arg(points)?;
        let pts = rows(&arr)?;
        let inner = &mut self.inner;
        let r = py.detach(|| with_tracker!(inner, t => t.step(pts, None)));
        self.frame += 1;
        Ok(self.result(r))
    }

    /// shape_mesh(resolution=64) -> (vertices, faces)
    ///
    /// The current shape: vertices (V x 3 float32, object frame, metres; move them with the
    /// pose) and faces (F x 3 uint32). At resolution 20 it is the mesh of `sdftrack track`'s
    /// /sdftrack/shape messages, at 64 the one `sdftrack eval` scores.
    #[pyo3(signature = (resolution=64))]
    fn shape_mesh<'py>(&self, py: Python<'py>, resolution: usize) -> PyResult<MeshArrays<'py>> {
        if !self.started {
            return Err(TrackError::new_err(
                "no shape before init: start the track with init(points, box)",
            ));
        }
        let (code, size) = with_tracker!(&self.inner, t => (*t.code(), t.size()));
        mesh_any(py, self.model.model, &code, size, resolution)
    }

    /// The current pose (x, y, z, yaw).
    #[getter]
    fn pose(&self) -> (f32, f32, f32, f32) {
        let p = with_tracker!(&self.inner, t => t.pose());
        (p.x, p.y, p.z, p.yaw)
    }
    /// The current shape code (64 float32).
    #[getter]
    fn code<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        with_tracker!(&self.inner, t => PyArray1::from_slice(py, t.code()))
    }
    /// The box size fixed at the first frame (l, w, h).
    #[getter]
    fn size(&self) -> (f32, f32, f32) {
        let s = with_tracker!(&self.inner, t => t.size());
        (s[0], s[1], s[2])
    }
    /// Object-to-model scale of the track.
    #[getter]
    fn model_scale(&self) -> f32 {
        with_tracker!(&self.inner, t => t.model_scale())
    }
    /// The history's points (object frame, metres), N x 3 float32.
    #[getter]
    fn history<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let pts: Vec<[f32; 3]> = with_tracker!(&self.inner, t => {
            let mut h = Vec::new();
            t.for_each_history_point(|p| h.push(p));
            h
        });
        points_array(py, &pts)
    }
    /// Frames tracked since init (0 right after init).
    #[getter]
    fn frame_index(&self) -> usize {
        self.frame
    }
    /// "f32" or "int8".
    #[getter]
    fn model_format(&self) -> &'static str {
        match self.inner {
            Inner::F32(_) | Inner::DeviceF32(_) => "f32",
            Inner::Int8(_) | Inner::DeviceInt8(_) => "int8",
        }
    }
    /// The CRC-32 of the model's blob (as the output logs' metadata name it).
    #[getter]
    fn model_crc32(&self) -> u32 {
        self.model.crc
    }
    /// The tracker settings, as the output logs' metadata record them.
    #[getter]
    fn settings(&self) -> String {
        format!("{:?}", self.config)
    }

    fn __repr__(&self) -> String {
        format!(
            "Tracker(model={}/{:08x}, frame_index={}, started={})",
            self.model_format(),
            self.model.crc,
            self.frame,
            self.started
        )
    }
}

// ---------------------------------------------------------------------------------------------
// Logs

/// One scan of a log: its time, frame, points and the boxes logged for it.
#[pyclass(module = "sdftrack._native", frozen)]
#[derive(Debug)]
struct Scan {
    index: usize,
    scan: LogScan,
    boxes: Vec<(String, BoundingBox)>,
}

#[pymethods]
impl Scan {
    /// Position in the log (0-based).
    #[getter]
    fn index(&self) -> usize {
        self.index
    }
    /// Log time (ns).
    #[getter]
    fn time_ns(&self) -> u64 {
        self.scan.time_ns
    }
    /// The frame the points are in.
    #[getter]
    fn frame_id(&self) -> &str {
        &self.scan.frame_id
    }
    /// The points (N x 3 float32, the message's pose applied).
    #[getter]
    fn points<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        points_array(py, &self.scan.points)
    }
    /// The boxes of this scan: {track id: (x, y, z, yaw, l, w, h)}.
    #[getter]
    fn boxes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (id, b) in &self.boxes {
            d.set_item(id, box_tuple(b))?;
        }
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "Scan(index={}, time_ns={}, points={}, boxes={})",
            self.index,
            self.scan.time_ns,
            self.scan.points.len(),
            self.boxes.len()
        )
    }
}

/// A log read by `read_log`: iterate it for its scans; `len()` is their number.
#[pyclass(module = "sdftrack._native")]
#[derive(Debug)]
struct Log {
    log: Tracklet,
    next: usize,
}

impl Log {
    fn scan(&self, i: usize) -> Option<Scan> {
        let scan = self.log.scans.get(i)?.clone();
        let boxes = self
            .log
            .boxes
            .get(i)
            .map(|bs| bs.iter().map(|b| (b.track_id.clone(), b.bbox)).collect())
            .unwrap_or_default();
        Some(Scan {
            index: i,
            scan,
            boxes,
        })
    }
}

#[pymethods]
impl Log {
    fn __len__(&self) -> usize {
        self.log.scans.len()
    }
    fn __iter__(mut slf: PyRefMut<'_, Self>) -> PyRefMut<'_, Self> {
        slf.next = 0;
        slf
    }
    fn __next__(&mut self) -> Option<Scan> {
        let s = self.scan(self.next)?;
        self.next += 1;
        Some(s)
    }
    fn __getitem__(&self, i: isize) -> PyResult<Scan> {
        let n = self.log.scans.len() as isize;
        let k = if i < 0 { i + n } else { i };
        if k < 0 || k >= n {
            return Err(pyo3::exceptions::PyIndexError::new_err(format!(
                "scan {i} of a log with {n} scans"
            )));
        }
        self.scan(k as usize)
            .ok_or_else(|| pyo3::exceptions::PyIndexError::new_err("scan index"))
    }
    /// The log's metadata records: {name: {key: value}}.
    #[getter]
    fn metadata<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (name, kv) in &self.log.metadata {
            let inner = PyDict::new(py);
            for (k, v) in kv {
                inner.set_item(k, v)?;
            }
            d.set_item(name, inner)?;
        }
        Ok(d)
    }
    /// The true shape's surface samples (object frame; simulated logs only), or None.
    #[getter]
    fn true_surface<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.log
            .true_surface
            .as_deref()
            .map(|s| points_array(py, s))
            .transpose()
    }
    fn __repr__(&self) -> String {
        format!("Log(scans={})", self.log.scans.len())
    }
}

/// read_log(path, points_topic=None, boxes_topic=None, track_id=None) -> Log
///
/// Reads an MCAP log as `sdftrack track` does (foxglove.PointCloud or ROS 2 PointCloud2
/// scans, foxglove.SceneUpdate boxes, uncompressed or zstd chunks, CRCs checked). Iterate
/// the result for its scans. `track_id` keeps only that track's boxes.
#[pyfunction]
#[pyo3(signature = (path, points_topic=None, boxes_topic=None, track_id=None))]
fn read_log(
    py: Python<'_>,
    path: PathBuf,
    points_topic: Option<String>,
    boxes_topic: Option<String>,
    track_id: Option<String>,
) -> PyResult<Log> {
    let opts = ReadOptions {
        points_topic,
        boxes_topic,
        track_id,
    };
    let log = py
        .detach(|| sdftrack::log::read_tracklet_file(&path, &opts))
        .map_err(|e| LogError::new_err(e.to_string()))?;
    Ok(Log { log, next: 0 })
}

// ---------------------------------------------------------------------------------------------
// Quantisation

/// quantize(model=None, rounding="gptq", out=None) -> bytes
///
/// The int8 form of an f32 model (None: the shipped one), as `sdftrack quantize` makes it:
/// int8 weights per channel ("gptq" or "nearest" rounding), int16 activations. Returns the
/// blob; with `out` also writes it there, by the command's output rules (never over an
/// input, a link or a folder; nothing half-written). `Tracker(model=blob)` tracks with it.
#[pyfunction]
#[pyo3(signature = (model=None, rounding="gptq", out=None))]
fn quantize<'py>(
    py: Python<'py>,
    model: Option<&Bound<'py, PyAny>>,
    rounding: &str,
    out: Option<PathBuf>,
) -> PyResult<Bound<'py, PyBytes>> {
    use sdftrack::quantize::{quantize_standard_with, QuantizeOptions, WeightRounding};
    let rounding = match rounding {
        "gptq" => WeightRounding::Gptq,
        "nearest" => WeightRounding::Nearest,
        other => {
            return Err(PyValueError::new_err(format!(
                "rounding {other:?}: expected \"gptq\" or \"nearest\""
            )))
        }
    };
    let mut model_path: Option<PathBuf> = None;
    let f32_model: Box<DefaultMlp> = match model {
        None => sdftrack::model_io::load_default(),
        Some(m) if m.is_none() => sdftrack::model_io::load_default(),
        Some(m) => {
            if let Ok(b) = m.cast::<PyBytes>() {
                parse_model(b.as_bytes())
                    .map_err(|e| ModelError::new_err(format!("model bytes: {e}")))?
            } else {
                let p: PathBuf = m.extract().map_err(|_| {
                    PyTypeError::new_err("model must be None, a path (str or os.PathLike) or bytes")
                })?;
                let (m, _) = read_model_file(&p, parse_model)
                    .map_err(|e| ModelError::new_err(e.to_string()))?;
                model_path = Some(p);
                m
            }
        }
    };
    let staged = match &out {
        Some(o) => {
            let inputs: Vec<(&str, &std::path::Path)> = model_path
                .as_deref()
                .map(|p| ("--model", p))
                .into_iter()
                .collect();
            Some(
                sdftrack::output::Staged::prepare(&inputs, &[("--out", o.as_path())])
                    .map_err(|e| OutputError::new_err(format!("{e:#}")))?,
            )
        }
        None => None,
    };
    let options = QuantizeOptions {
        rounding,
        ..QuantizeOptions::default()
    };
    let blob = py.detach(|| -> Result<Vec<u8>, String> {
        let q = quantize_standard_with(&*f32_model, &options).map_err(|e| e.to_string())?;
        let mut blob = vec![0u8; DefaultQMlp::BLOB_LEN];
        let n = q.encode_blob(&mut blob).map_err(|e| e.to_string())?;
        blob.truncate(n);
        Ok(blob)
    });
    let blob = blob.map_err(ModelError::new_err)?;
    if let (Some(s), Some(o)) = (staged, &out) {
        std::fs::write(s.temp_path(0), &blob)
            .map_err(|e| OutputError::new_err(format!("{}: cannot write: {e}", o.display())))?;
        s.commit()
            .map_err(|e| OutputError::new_err(format!("{e:#}")))?;
    }
    Ok(PyBytes::new(py, &blob))
}

// ---------------------------------------------------------------------------------------------
// Metrics (docs/metrics.md)

fn boxes_pair(a: &Bound<'_, PyAny>, b: &Bound<'_, PyAny>) -> PyResult<(BoundingBox, BoundingBox)> {
    Ok((box_arg(a)?, box_arg(b)?))
}

/// iou_3d(a, b) -> float: the 3D IoU of two boxes (x, y, z, yaw, l, w, h) rotated about z.
#[pyfunction]
fn iou_3d(a: &Bound<'_, PyAny>, b: &Bound<'_, PyAny>) -> PyResult<f32> {
    let (a, b) = boxes_pair(a, b)?;
    Ok(metrics::iou_3d(&a, &b))
}

/// center_distance(a, b) -> float: the distance (m) between two boxes' centres.
#[pyfunction]
fn center_distance(a: &Bound<'_, PyAny>, b: &Bound<'_, PyAny>) -> PyResult<f32> {
    let (a, b) = boxes_pair(a, b)?;
    Ok(metrics::center_distance(&a, &b))
}

/// `acc` after `push` has given it every one of `values`, in order.
fn pushed<A>(mut acc: A, values: Vec<f32>, push: impl Fn(&mut A, f32)) -> A {
    for v in values {
        push(&mut acc, v);
    }
    acc
}

/// success(ious) -> float: Success (x100), the area under the IoU success curve.
#[pyfunction]
fn success(ious: Vec<f32>) -> f64 {
    pushed(SuccessPrecision::new(), ious, |sp, i| sp.push(i, 0.0)).success()
}

/// precision(distances) -> float: Precision (x100) over centre distances (m), 0 to 2 m.
#[pyfunction]
fn precision(distances: Vec<f32>) -> f64 {
    pushed(SuccessPrecision::new(), distances, |sp, d| sp.push(1.0, d)).precision()
}

/// accuracy(ious) -> float: the mean IoU, in [0, 1].
#[pyfunction]
fn accuracy(ious: Vec<f32>) -> f64 {
    pushed(Accuracy::new(), ious, Accuracy::push).value()
}

/// robustness(ious) -> float: LiDAR_SOT's robustness of one tracklet, in [0, 1].
#[pyfunction]
fn robustness(ious: Vec<f32>) -> f64 {
    pushed(Robustness::new(), ious, Robustness::push).finish()
}

/// Metrics()
///
/// Success, Precision, Accuracy and Robustness pooled over tracklets, as `sdftrack eval`
/// pools them: `push` every scored frame (leave out each tracklet's first, given frame),
/// `end_tracklet` after each tracklet.
#[pyclass(module = "sdftrack._native")]
#[derive(Debug, Default)]
struct Metrics {
    m: TrackingMetrics,
}

pymethods_with_getters! {
    Metrics {
        #[new]
        fn new() -> Self {
            Self::default()
        }
        /// push(iou, distance): one frame of the open tracklet.
        fn push(&mut self, iou: f32, distance: f32) {
            self.m.push(iou, distance);
        }
        /// push_boxes(truth, predicted) -> (iou, distance): one frame from two boxes.
        fn push_boxes(
            &mut self,
            truth: &Bound<'_, PyAny>,
            predicted: &Bound<'_, PyAny>,
        ) -> PyResult<(f32, f32)> {
            let (g, p) = boxes_pair(truth, predicted)?;
            Ok(self.m.push_boxes(&g, &p))
        }
        /// Closes the open tracklet.
        fn end_tracklet(&mut self) {
            self.m.end_tracklet();
        }
    }
    methods of (m) {
        /// Success (x100).
        success: f64,
        /// Precision (x100).
        precision: f64,
        /// Accuracy, in [0, 1].
        accuracy: f64,
        /// Robustness, in [0, 1] (length-weighted over tracklets).
        robustness: f64,
        /// Frames pushed.
        frames: u32,
        /// Tracklets closed.
        tracklets: u32,
    }
    {}
}

// ---------------------------------------------------------------------------------------------
// Batch runs (the units of work of the Ray driver in sdftrack.batch)

/// A `#[pyfunction]` whose parameters end with the batch settings, keywords with
/// `sdftrack batch`'s defaults: preset="fast", model=None, mesh=False, points_topic=None,
/// boxes_topic=None, no_shape_loss=False, no_chamfer=False, no_regulariser=False and
/// adapt_frames=None. The body calls the closure it names after `=>` for the `Settings`
/// (raising ValueError for an unknown preset) at the point where it wants them checked.
macro_rules! batch_pyfunction {
    (
        $(#[$meta:meta])*
        fn $name:ident<$lt:lifetime>(
            $py:ident $(, $arg:ident: $argty:ty $(= $default:tt)?)* $(,)?
        ) -> $ret:ty => $settings:ident $body:block
    ) => {
        $(#[$meta])*
        #[pyfunction]
        #[pyo3(signature = ($($arg $(= $default)?,)* preset="fast", model=None, mesh=false, points_topic=None, boxes_topic=None, no_shape_loss=false, no_chamfer=false, no_regulariser=false, adapt_frames=None))]
        #[allow(clippy::too_many_arguments)]
        fn $name<$lt>(
            $py: Python<$lt>,
            $($arg: $argty,)*
            preset: &str,
            model: Option<PathBuf>,
            mesh: bool,
            points_topic: Option<String>,
            boxes_topic: Option<String>,
            no_shape_loss: bool,
            no_chamfer: bool,
            no_regulariser: bool,
            adapt_frames: Option<u32>,
        ) -> $ret {
            let $settings = move || -> PyResult<Settings> {
                Ok(Settings {
                    tracker: flags(
                        preset,
                        no_shape_loss,
                        no_chamfer,
                        no_regulariser,
                        adapt_frames,
                    )?,
                    model,
                    points_topic,
                    boxes_topic,
                    mesh,
                })
            };
            $body
        }
    };
}

fn entry_dict<'py>(py: Python<'py>, e: &Entry) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("index", e.index)?;
    d.set_item("line", e.line)?;
    d.set_item("log", &e.log)?;
    d.set_item("log_path", e.log_path.display().to_string())?;
    d.set_item("spec", &e.spec)?;
    d.set_item("name", e.output_name())?;
    Ok(d)
}

fn entry_from(d: &Bound<'_, PyDict>) -> PyResult<Entry> {
    let get = |k: &str| -> PyResult<Bound<'_, PyAny>> {
        d.get_item(k)?
            .ok_or_else(|| PyValueError::new_err(format!("entry: no {k:?}")))
    };
    let index: usize = get("index")?.extract()?;
    let line: usize = get("line")?.extract()?;
    let log: String = get("log")?.extract()?;
    let spec: String = get("spec")?.extract()?;
    let log_path: PathBuf = get("log_path")?.extract()?;
    let mut e = Entry::new(index, line, &log, &spec, std::path::Path::new(""))
        .map_err(|why| BatchError::new_err(format!("entry {index}: {why}")))?;
    e.log_path = log_path;
    Ok(e)
}

/// read_manifest(path) -> list[dict]
///
/// The entries of a batch manifest (as `sdftrack batch` reads it): dicts with index, line,
/// log, log_path (resolved against the manifest's folder), spec and name (the stem of the
/// entry's output files).
#[pyfunction]
fn read_manifest<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyList>> {
    let m = batch::read_manifest(&path).map_err(py_err)?;
    let list = PyList::empty(py);
    for e in &m.entries {
        list.append(entry_dict(py, e)?)?;
    }
    Ok(list)
}

batch_pyfunction! {
    /// batch_pending(manifest, outdir, shard=(0, 1), preset="fast", model=None, mesh=False, ...)
    ///   -> (list[dict], int)
    ///
    /// Creates `outdir` if needed and returns the entries of the shard still to track and how
    /// many are complete. Raises BatchError, before any work, when `outdir` holds result files of
    /// another manifest or other settings (as `sdftrack batch` refuses them).
    fn batch_pending<'py>(
        py,
        manifest: PathBuf,
        outdir: PathBuf,
        shard: (usize, usize) = (0, 1),
    ) -> PyResult<(Bound<'py, PyList>, usize)> => batch_settings {
        let s = batch_settings()?;
        let shard = Shard::parse(&format!("{}/{}", shard.0, shard.1))
            .map_err(|e| PyValueError::new_err(format!("shard {e}")))?;
        let m = batch::read_manifest(&manifest).map_err(py_err)?;
        let crc = BatchModel::load(s.model.as_deref()).map_err(py_err)?.crc;
        batch::prepare_outdir(&outdir).map_err(py_err)?;
        let mine = m.entries.iter().filter(|e| shard.contains(e.index));
        let (todo, done) = batch::pending(mine, &outdir, &s, crc).map_err(py_err)?;
        let list = PyList::empty(py);
        for e in todo {
            list.append(entry_dict(py, e)?)?;
        }
        Ok((list, done))
    }
}

batch_pyfunction! {
    /// batch_entry(entry, outdir, entries, threads=1, preset="fast", model=None, mesh=False, ...)
    ///   -> dict
    ///
    /// Tracks one manifest entry (a dict from `read_manifest`) and writes its outputs into
    /// `outdir` exactly as `sdftrack batch` does, unless they are complete already. `entries` is
    /// the manifest's entry count. Returns {"skipped", "frames", "seconds", "warnings"}; raises
    /// LogError, ModelError, TrackError or BatchError with the command's message. Runs without
    /// the GIL on `threads` worker threads (meshing only; results do not depend on it).
    fn batch_entry<'py>(
        py,
        entry: &Bound<'py, PyDict>,
        outdir: PathBuf,
        entries: usize,
        threads: usize = 1,
    ) -> PyResult<Bound<'py, PyDict>> => batch_settings {
        let e = entry_from(entry)?;
        let s = batch_settings()?;
        let outcome = py.detach(|| -> anyhow::Result<batch::Outcome> {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads.max(1))
                .build()
                .map_err(|err| anyhow::anyhow!("cannot start {threads} worker threads: {err}"))?;
            pool.install(|| {
                let m = BatchModel::load(s.model.as_deref())?;
                batch::prepare_outdir(&outdir)?;
                batch::run_entry(&e, entries, &outdir, &s, &m)
            })
        });
        let o = outcome.map_err(py_err)?;
        let d = PyDict::new(py);
        d.set_item("skipped", o.skipped)?;
        d.set_item("frames", o.frames)?;
        d.set_item("seconds", o.seconds)?;
        d.set_item("warnings", o.warnings)?;
        Ok(d)
    }
}

batch_pyfunction! {
    /// batch_describe(preset="fast", model=None, mesh=False, ...) -> dict
    ///
    /// What a batch's files record of its settings: {"label", "settings", "model_crc32", "mesh"}.
    fn batch_describe<'py>(py) -> PyResult<Bound<'py, PyDict>> => batch_settings {
        let s = batch_settings()?;
        let crc = BatchModel::load(s.model.as_deref()).map_err(py_err)?.crc;
        let d = PyDict::new(py);
        d.set_item("label", s.tracker.label())?;
        d.set_item("settings", format!("{:?}", s.tracker.config()))?;
        d.set_item("model_crc32", format!("{crc:08x}"))?;
        d.set_item("mesh", s.mesh)?;
        Ok(d)
    }
}

/// write_summary(outdir, name, text) -> str
///
/// Writes a summary file into `outdir` by the output rules (atomically); returns its path.
#[pyfunction]
fn write_summary(outdir: PathBuf, name: &str, text: &str) -> PyResult<String> {
    let v: serde_json::Value = serde_json::from_str(text)
        .map_err(|e| PyValueError::new_err(format!("summary: not JSON ({e})")))?;
    batch::write_summary(&outdir, name, &v)
        .map(|p| p.display().to_string())
        .map_err(py_err)
}

/// The Python module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("SdftrackError", py.get_type::<SdftrackError>())?;
    m.add("LogError", py.get_type::<LogError>())?;
    m.add("ModelError", py.get_type::<ModelError>())?;
    m.add("TrackError", py.get_type::<TrackError>())?;
    m.add("OutputError", py.get_type::<OutputError>())?;
    m.add("BatchError", py.get_type::<BatchError>())?;
    m.add("RESULT_FORMAT", batch::RESULT_FORMAT)?;
    m.add("SUMMARY_FORMAT", batch::SUMMARY_FORMAT)?;
    m.add_class::<Tracker>()?;
    m.add_class::<FrameResult>()?;
    m.add_class::<Scan>()?;
    m.add_class::<Log>()?;
    m.add_class::<Metrics>()?;
    for f in [
        wrap_pyfunction!(read_log, m)?,
        wrap_pyfunction!(mesh_code, m)?,
        wrap_pyfunction!(quantize, m)?,
        wrap_pyfunction!(iou_3d, m)?,
        wrap_pyfunction!(center_distance, m)?,
        wrap_pyfunction!(success, m)?,
        wrap_pyfunction!(precision, m)?,
        wrap_pyfunction!(accuracy, m)?,
        wrap_pyfunction!(robustness, m)?,
        wrap_pyfunction!(read_manifest, m)?,
        wrap_pyfunction!(batch_pending, m)?,
        wrap_pyfunction!(batch_entry, m)?,
        wrap_pyfunction!(batch_describe, m)?,
        wrap_pyfunction!(write_summary, m)?,
    ] {
        m.add_function(f)?;
    }
    Ok(())
}
