//! The tracker part of `cargo xtask cross`: prepares the tracker images' data, tracks the
//! same tracklet natively, and turns the images' measurements into the footprint and speed
//! report.
//!
//! Both sides run `sdftrack_core::track::Tracker` with the embedded capacities (256 points
//! per frame, 1024 history voxels, 2048 slots), `TrackerConfig::fast()`, frame 0 as `init`
//! with the first box and `step(points, None)` after it (the host through
//! `sdftrack::pipeline::track_embedded`), on the same decoded points and the same models:
//! the f32 model file, the int8 model quantised from it here and read back from its blob
//! as the device reads it, and the shipped int8 device model (narrower than the default).

use crate::golden_stream::CaseValues;
use crate::track_data::{self, CroppedTracklet};
use anyhow::{bail, Context, Result};
use sdftrack::core::golden;
use sdftrack::core::model::{DefaultMlp, DefaultQMlp, DeviceQMlp};
use sdftrack::core::track::TrackerConfig;
use sdftrack::model_io::{encode_model, load_model_file};
use sdftrack::pipeline::{track_embedded, TrackOptions};
use std::path::Path;

/// Values per frame the images emit (`tests/firmware/src/track_run.rs`): pose x, y, z,
/// yaw bits, points used, iterations.
pub const VALUES_PER_FRAME: usize = 6;
/// Iterations of the firmware's calibration loop (2 instructions each).
const CALIBRATION_LOOPS: u64 = 1_000_000;
/// QEMU virtual-clock instructions per timer tick under `-icount shift=0`.
const INSTRUCTIONS_PER_TICK: u64 = 40;
/// Points per decoder call in the firmware's kernel timings (`sdftrack_core::model::BLOCK`).
const DECODER_BLOCK: usize = sdftrack::core::model::BLOCK;
/// The speed goal with the int8 model.
pub const GOAL_FPS: f64 = 5.0;

/// Clock of the reference part (STM32F4-class Cortex-M4F).
pub const CLOCK_HZ: f64 = 168e6;
/// Cycles per instruction assumed for the M4F running from flash with wait states (the ART
/// accelerator hides most of them; FPU and MAC instructions are single-cycle, loads two).
/// One round figure for the quick table of `cross`; `cargo xtask m4-cycles` prices each
/// image's measured instruction mix instead (see `m4_timing`).
pub const CPI: f64 = 1.25;

/// The tracker images and their models.
pub const TRACK_IMAGES: &[(&str, &str)] = &[
    ("track_f32", "f32 model in flash (.rodata)"),
    ("track_int8", "int8 blob in flash, loaded into RAM"),
    (
        "track_device",
        "int8 device model in flash, loaded into RAM",
    ),
];

/// One tracked run of an image: its `track_NAME` cases.
pub struct ImageRun {
    /// `NAME`.
    pub name: &'static str,
    /// The image that runs it.
    pub image: &'static str,
    /// Its preset.
    pub config: TrackerConfig,
}

/// The tracked runs. The int8 image runs the `embedded` preset after `fast`.
pub const TRACK_RUNS: &[ImageRun] = &[
    ImageRun {
        name: "f32",
        image: "track_f32",
        config: TrackerConfig::fast(),
    },
    ImageRun {
        name: "int8",
        image: "track_int8",
        config: TrackerConfig::fast(),
    },
    ImageRun {
        name: "int8_embedded",
        image: "track_int8",
        config: TrackerConfig::embedded(),
    },
    ImageRun {
        name: "device_embedded",
        image: "track_device",
        config: TrackerConfig::embedded(),
    },
];

/// What the native side needs.
#[derive(Debug)]
pub struct Prepared {
    /// The decoded tracklet.
    pub tracklet: CroppedTracklet,
    /// The f32 model.
    pub f32_model: Box<DefaultMlp>,
    /// The int8 model, read back from its blob.
    pub int8_model: Box<DefaultQMlp>,
    /// The shipped int8 device model.
    pub device_model: Box<DeviceQMlp>,
    /// A line describing the data.
    pub summary: String,
}

/// Writes `tracklet.sdtk`, `model_f32.sdfm` and `model_int8.sdfm` into `dir` (the folder
/// the firmware's build script reads through `SDFTRACK_FIRMWARE_DATA`), only rewriting files
/// whose contents changed so the firmware is not rebuilt needlessly.
pub fn prepare(root: &Path, dir: &Path) -> Result<Prepared> {
    let model_rel = Path::new("core/models/default.sdfm");
    let model_path = root.join(model_rel);
    let mut f32_model = load_model_file(&model_path)?;
    let mut f32_blob =
        std::fs::read(&model_path).with_context(|| format!("reading {}", model_path.display()))?;
    let mut model_note = format!("model {}", model_rel.display());
    if is_all_zero(&f32_model) {
        // The untrained placeholder: SDF 0 everywhere, no gradient to track with, and its
        // int8 form is not a valid model (zero output scale). The seeded golden model is a
        // real, if untrained, decoder that exercises every path.
        golden::golden_model(&mut f32_model);
        f32_blob = encode_model(&f32_model)
            .map_err(|e| anyhow::anyhow!("encoding the golden model: {e}"))?;
        model_note = format!(
            "{} is the all-zero placeholder: using the seeded golden model (seed {:#x}) instead",
            model_rel.display(),
            golden::MODEL_SEED
        );
    }
    let q = track_data::quantize_model(&f32_model)?;
    let int8_blob = track_data::int8_blob(&q)?;
    let mut int8_model = Box::new(DefaultQMlp::zeroed());
    int8_model
        .load_blob(&int8_blob)
        .map_err(|e| anyhow::anyhow!("reading back the int8 blob: {e}"))?;
    let device_rel = Path::new("core/models/device_int8.sdfm");
    let device_path = root.join(device_rel);
    let device_blob = std::fs::read(&device_path)
        .with_context(|| format!("reading {}", device_path.display()))?;
    let device_model = sdftrack::model_io::parse_qmodel_dims(&device_blob)
        .map_err(|e| anyhow::anyhow!("{}: {e}", device_rel.display()))?;
    let enc = track_data::encode_tracklet()?;
    let tracklet = track_data::decode_tracklet(&enc.bytes)?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    for (name, bytes) in [
        ("tracklet.sdtk", &enc.bytes),
        ("model_f32.sdfm", &f32_blob),
        ("model_int8.sdfm", &int8_blob),
        ("model_device.sdfm", &device_blob),
    ] {
        let path = dir.join(name);
        if std::fs::read(&path).ok().as_ref() != Some(bytes) {
            std::fs::write(&path, bytes).with_context(|| format!("writing {}", path.display()))?;
        }
    }
    let counts: Vec<usize> = tracklet.frames.iter().map(Vec::len).collect();
    let summary = format!(
        "{model_note}\n  mini-suite tracklet 0, {} frames; every {}th point of each scan, cropped to the \
         first box x{} at each true pose: {} points ({}-{} a frame, {} before decimation), \
         {} B as i16; int8 blob {} B, device model {} B",
        tracklet.frames.len(),
        enc.decimation,
        track_data::CROP_SCALE,
        tracklet.total_points(),
        counts.iter().min().copied().unwrap_or(0),
        counts.iter().max().copied().unwrap_or(0),
        enc.cropped_points,
        enc.bytes.len(),
        int8_blob.len(),
        device_blob.len()
    );
    Ok(Prepared {
        tracklet,
        f32_model,
        int8_model,
        device_model,
        summary,
    })
}

fn is_all_zero(m: &DefaultMlp) -> bool {
    let zero = |v: &[f32]| v.iter().all(|&x| x == 0.0);
    m.w1p.iter().all(|r| zero(r))
        && m.w1z.iter().all(|r| zero(r))
        && zero(&m.b1)
        && m.w.iter().flatten().all(|r| zero(r))
        && m.b.iter().all(|r| zero(r))
        && zero(&m.w5)
        && m.b5 == 0.0
        && zero(&m.mean_code)
}

/// Tracks the tracklet on the host with `model` and `config` (on the widest kernels the CPU
/// has); the values the images emit.
pub fn native<D: sdftrack::accel::HostDecoder>(
    model: &D,
    t: &CroppedTracklet,
    config: TrackerConfig,
) -> Result<Vec<u32>> {
    let opts = TrackOptions {
        config,
        ..TrackOptions::default()
    };
    let run = track_embedded(model, &t.to_tracklet(), &opts)
        .map_err(|e| anyhow::anyhow!("tracking natively: {e}"))?;
    let mut out = Vec::with_capacity(run.frames.len() * VALUES_PER_FRAME);
    for f in &run.frames {
        let p = f.result.pose;
        out.extend([p.x, p.y, p.z, p.yaw].map(f32::to_bits));
        out.push(u32::from(f.result.points_used));
        out.push(u32::from(f.result.iterations));
    }
    Ok(out)
}

impl Prepared {
    /// [`native`] for `run`, with the model its image holds.
    pub fn native_run(&self, run: &ImageRun) -> Result<Vec<u32>> {
        match run.image {
            "track_f32" => native(&*self.f32_model, &self.tracklet, run.config),
            "track_device" => native(&*self.device_model, &self.tracklet, run.config),
            _ => native(&*self.int8_model, &self.tracklet, run.config),
        }
    }
}

/// An image's measurements.
#[derive(Debug, Clone)]
pub struct Measured {
    /// Stack high-water mark of the start-up (model load, tracker built by value), bytes.
    pub setup_stack: u64,
    /// Stack high-water mark of the tracking (`init` and every `step`), bytes.
    pub track_stack: u64,
    /// Instructions per frame (frame 0 = init).
    pub instructions: Vec<u64>,
    /// Instructions per point of a decoder call on a block of points: forward, backward
    /// (df/dp), backward with df/dz.
    pub per_point: [f64; 3],
}

impl Measured {
    /// The stack the image needs: the larger of the two phases.
    pub fn stack(&self) -> u64 {
        self.setup_stack.max(self.track_stack)
    }
}

/// Reads `track_NAME.meta` and `.ticks`; checks the instruction counter against the
/// calibration loop.
pub fn measured(values: &CaseValues, name: &str) -> Result<Measured> {
    let meta = values
        .get(&format!("track_{name}.meta"))
        .with_context(|| format!("track_{name} emitted no measurements"))?;
    let ticks = values
        .get(&format!("track_{name}.ticks"))
        .with_context(|| format!("track_{name} emitted no timings"))?;
    let [setup_stack, track_stack, calib, dwt, frames] = meta.as_slice() else {
        bail!("track_{name}.meta has {} values, 5 expected", meta.len());
    };
    if ticks.len() != *frames as usize {
        bail!("track_{name}: {} timings for {frames} frames", ticks.len());
    }
    // The calibration loop is 2 * CALIBRATION_LOOPS instructions; the counter must say so
    // (to one tick), or the icount assumption is wrong.
    let expected = 2 * CALIBRATION_LOOPS;
    let got = u64::from(*calib) * INSTRUCTIONS_PER_TICK;
    if got.abs_diff(expected) > 2 * INSTRUCTIONS_PER_TICK {
        bail!(
            "track_{name}: the calibration loop of {expected} instructions took {calib} timer \
             ticks ({got} instructions at {INSTRUCTIONS_PER_TICK}/tick): QEMU is not counting \
             1 ns per instruction (-icount shift=0)"
        );
    }
    let kernels = values
        .get(&format!("track_{name}.kernels"))
        .with_context(|| format!("track_{name} emitted no kernel timings"))?;
    let [fwd, bwd, bwd_dz] = kernels.as_slice() else {
        bail!(
            "track_{name}.kernels has {} values, 3 expected",
            kernels.len()
        );
    };
    let per_point = [fwd, bwd, bwd_dz]
        .map(|&t| (u64::from(t) * INSTRUCTIONS_PER_TICK) as f64 / DECODER_BLOCK as f64);
    if *dwt != 0 {
        println!("  note: DWT CYCCNT counted {dwt} over the calibration loop");
    }
    Ok(Measured {
        per_point,
        setup_stack: u64::from(*setup_stack),
        track_stack: u64::from(*track_stack),
        instructions: ticks
            .iter()
            .map(|&t| u64::from(t) * INSTRUCTIONS_PER_TICK)
            .collect(),
    })
}

/// The speed table: instructions per frame and what they mean at [`CLOCK_HZ`] and [`CPI`].
pub fn speed_table(rows: &[(&str, &Measured)]) -> String {
    let mut s = format!(
        "  {:<14} {:>14} {:>14} {:>14} {:>11} {:>10}\n",
        "model", "init instr", "step mean", "step max", "ms/frame", "frames/s"
    );
    for (name, m) in rows {
        let steps = m.instructions.get(1..).unwrap_or(&[]);
        let mean = if steps.is_empty() {
            0.0
        } else {
            steps.iter().sum::<u64>() as f64 / steps.len() as f64
        };
        let max = steps.iter().max().copied().unwrap_or(0);
        let secs = mean * CPI / CLOCK_HZ;
        s += &format!(
            "  {:<14} {:>14} {:>14.0} {:>14} {:>11.1} {:>10.2}\n",
            name,
            m.instructions.first().copied().unwrap_or(0),
            mean,
            max,
            1e3 * secs,
            if secs > 0.0 { 1.0 / secs } else { 0.0 }
        );
    }
    s += &format!(
        "  decoder, instructions per point (block of {DECODER_BLOCK}):\n  {:<14} {:>10} {:>10} {:>14}\n",
        "model", "forward", "backward", "backward+dz"
    );
    for (name, m) in rows {
        s += &format!(
            "  {:<14} {:>10.0} {:>10.0} {:>14.0}\n",
            name, m.per_point[0], m.per_point[1], m.per_point[2]
        );
    }
    let budget = CLOCK_HZ / (CPI * GOAL_FPS);
    for (name, m) in rows {
        let steps = m.instructions.get(1..).unwrap_or(&[]);
        let mean = steps.iter().sum::<u64>() as f64 / steps.len().max(1) as f64;
        let verdict = if mean <= budget {
            format!("{:.2}x of it: within", mean / budget)
        } else {
            format!("{:.1}x over", mean / budget)
        };
        s += &format!(
            "  {name}: {GOAL_FPS} frames/s needs <= {:.1} M instructions a frame; the mean step \
             is {:.1} M = {verdict} ({:.0} backward-pass equivalents a frame)\n",
            budget / 1e6,
            mean / 1e6,
            mean / m.per_point[1].max(1.0)
        );
    }
    s += &format!(
        "  instructions counted by QEMU -icount shift=0 (1 ns of virtual time per instruction, \
         read through the CMSDK timer at 25 MHz: 40-instruction resolution; DWT CYCCNT is not \
         modelled by QEMU and reads 0); frames/s = {:.0} MHz / ({CPI} CPI x mean step \
         instructions), an assumed CPI: `cargo xtask m4-cycles` prices the measured \
         instruction mix",
        CLOCK_HZ / 1e6
    );
    s
}
