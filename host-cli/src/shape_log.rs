//! Which frames of a track get a shape mesh in the output log, and the meshes.
//!
//! The code changes a little every frame while it adapts, and most changes do not move the
//! surface visibly at the log's mesh resolution. [`ShapeCadence`] meshes a track's first sound
//! frame, then a frame only when the surface has moved more than a threshold since the last
//! mesh written, and the track's last frame when its code differs from the last mesh's.
//! "Moved" is measured in model units (the normalised frame where the box's longest side is
//! 0.88): the largest change of the decoder's SDF, old code against new, over up to
//! [`PROBES`] vertices of the last mesh (points on the old surface, so the change is how far
//! the surface moved there).
//!
//! Only which frames carry a mesh depends on this; the tracking results do not. The CLI runs
//! it on its own thread while the tracker runs (`sdftrack track`).

use crate::shape::Mesh;
use crate::shape_eval::decoder_mesh;
use sdftrack_core::geometry::BoundingBox;
use sdftrack_core::model::SdfDecoder;

/// Grid resolution of the shape meshes in the output log (a light mesh for viewing;
/// `sdftrack mesh` exports finer ones). A cell is 1/20 of the box's longest side.
pub const LOG_MESH_RESOLUTION: usize = 20;

/// Default [`ShapeCadence`] threshold in model units: about 1 cm on a 4.5 m car, a twentieth
/// of a log mesh cell and about the LiDAR's range noise. On the standard suite's first
/// tracklet (142 frames) it writes 18 meshes where every code change made 131.
pub const DEFAULT_MESH_THRESHOLD: f32 = 0.002;

/// Most vertices of the last mesh the surface change is measured at (an even stride).
pub const PROBES: usize = 512;

/// A mesh to write for one frame of a track.
#[derive(Debug, Clone, PartialEq)]
pub struct ShapeMesh {
    /// The frame's index in its run (`TrackRun::frames`).
    pub frame: usize,
    /// Vertices in metres in the object frame (origin at the box centre, x along the heading).
    pub vertices: Vec<[f32; 3]>,
    /// Triangles indexing `vertices`.
    pub triangles: Vec<[u32; 3]>,
    /// How far the surface had moved since the previous mesh (model units; 0 for the first,
    /// infinite after an empty mesh).
    pub moved: f32,
}

/// The meshing decision of one track, fed its frames in order.
#[derive(Debug)]
pub struct ShapeCadence<'m, D: SdfDecoder<64>> {
    model: &'m D,
    threshold: f32,
    /// Half extents of the mesh box in model units.
    half: [f32; 3],
    /// Object-to-model scale.
    scale: f32,
    /// Code of the last mesh written.
    last_code: Option<[f32; 64]>,
    /// Probe points (model frame) on the last mesh and the SDF of its code there.
    probes: Vec<[f32; 3]>,
    probe_sdf: Vec<f32>,
}

impl<'m, D> ShapeCadence<'m, D>
where
    D: SdfDecoder<64> + Sync,
    D::Prepared: Sync,
{
    /// The cadence of a track that starts from `first_box`, with `threshold` in model units
    /// (0 meshes every frame whose code changed, as a log without a cadence would).
    pub fn new(model: &'m D, first_box: &BoundingBox, threshold: f32) -> Self {
        let scale = first_box.model_scale();
        ShapeCadence {
            model,
            threshold,
            half: [first_box.l, first_box.w, first_box.h].map(|v| 0.5 * v * scale),
            scale,
            last_code: None,
            probes: Vec::new(),
            probe_sdf: Vec::new(),
        }
    }

    /// The largest SDF change at the probes from the last mesh's code to `code` (infinite
    /// when the last mesh was empty: any change may make a surface appear).
    fn moved(&self, code: &[f32; 64]) -> f32 {
        if self.probes.is_empty() {
            return f32::INFINITY;
        }
        let mut now = vec![0.0f32; self.probes.len()];
        self.model
            .eval(&self.model.prepare(code), &self.probes, &mut now);
        now.iter()
            .zip(&self.probe_sdf)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, |m, d| if d > m || d.is_nan() { d } else { m })
    }

    /// Frame `frame` of the track (`code` after it; `sound` when its results are finite;
    /// `last` for the track's last frame): the mesh to write for it, if any. Errors only when
    /// the mesher cannot run (a bad resolution), never for the data.
    pub fn offer(
        &mut self,
        frame: usize,
        code: &[f32],
        sound: bool,
        last: bool,
    ) -> Result<Option<ShapeMesh>, String> {
        let Ok(code) = <[f32; 64]>::try_from(code) else {
            return Err(format!("a shape code of {} values, not 64", code.len()));
        };
        if !sound || self.last_code == Some(code) {
            return Ok(None);
        }
        let moved = if self.last_code.is_none() {
            0.0
        } else {
            let m = self.moved(&code);
            // NaN (a broken code) counts as moved; the mesh is then dropped below.
            if !(last || m > self.threshold || m.is_nan()) {
                return Ok(None);
            }
            m
        };
        let mesh: Mesh = decoder_mesh(self.model, &code, self.half, LOG_MESH_RESOLUTION)
            .map_err(|e| e.to_string())?;
        let s = 1.0 / self.scale;
        let vertices: Vec<[f32; 3]> = mesh.vertices.iter().map(|v| v.map(|c| c * s)).collect();
        if !vertices.iter().flatten().all(|c| c.is_finite()) {
            return Ok(None);
        }
        let stride = mesh.vertices.len().div_ceil(PROBES).max(1);
        self.probes = mesh.vertices.iter().step_by(stride).copied().collect();
        self.probe_sdf = vec![0.0; self.probes.len()];
        self.model.eval(
            &self.model.prepare(&code),
            &self.probes,
            &mut self.probe_sdf,
        );
        self.last_code = Some(code);
        Ok(Some(ShapeMesh {
            frame,
            vertices,
            triangles: mesh.triangles,
            moved,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sdftrack_core::geometry::Pose;

    fn car() -> BoundingBox {
        BoundingBox::new(Pose::new(10.0, 0.0, 0.8, 0.3), 4.5, 1.8, 1.5)
    }

    /// The mean code plus `t` along a fixed direction.
    fn code(model: &sdftrack_core::model::DefaultMlp, t: f32) -> Vec<f32> {
        model
            .mean_code
            .iter()
            .enumerate()
            .map(|(i, v)| v + t * if i % 2 == 0 { 0.1 } else { -0.1 })
            .collect()
    }

    #[test]
    fn first_and_last_frames_and_real_moves_are_meshed_small_moves_are_not() {
        let model = crate::model_io::load_default();
        let mut c = ShapeCadence::new(&*model, &car(), DEFAULT_MESH_THRESHOLD);
        let first = c
            .offer(0, &code(&model, 0.0), true, false)
            .unwrap()
            .unwrap();
        let far = c
            .offer(100, &code(&model, 0.5), true, true)
            .unwrap()
            .unwrap();
        assert!(
            !far.vertices.is_empty(),
            "the test's codes still give a surface"
        );
        let mut c = ShapeCadence::new(&*model, &car(), DEFAULT_MESH_THRESHOLD);
        assert_eq!(
            c.offer(0, &code(&model, 0.0), true, false).unwrap(),
            Some(first.clone())
        );
        assert_eq!(first.frame, 0);
        assert!(!first.triangles.is_empty());
        // In metres: the car's mesh spans about its length.
        let xs = first.vertices.iter().map(|v| v[0]);
        let span = xs.clone().fold(f32::MIN, f32::max) - xs.fold(f32::MAX, f32::min);
        assert!((3.0..5.0).contains(&span), "{span}");
        // The same code again, a tiny change, a broken frame: nothing.
        assert_eq!(c.offer(1, &code(&model, 0.0), true, false).unwrap(), None);
        assert_eq!(c.offer(2, &code(&model, 1e-4), true, false).unwrap(), None);
        assert_eq!(c.offer(3, &code(&model, 2.0), false, false).unwrap(), None);
        // A large change: meshed, and it says how far the surface moved.
        let big = c
            .offer(4, &code(&model, 0.5), true, false)
            .unwrap()
            .unwrap();
        assert!(big.moved > DEFAULT_MESH_THRESHOLD, "{}", big.moved);
        assert_eq!(big.frame, 4);
        // A small change after it is skipped, but not on the last frame.
        assert_eq!(
            c.offer(5, &code(&model, 0.5001), true, false).unwrap(),
            None
        );
        let last = c
            .offer(6, &code(&model, 0.5001), true, true)
            .unwrap()
            .unwrap();
        assert!(last.moved < DEFAULT_MESH_THRESHOLD);
        // Small changes add up: measured against the last mesh, not the previous frame.
        let mut meshed = 0;
        for k in 1..=200 {
            let t = 0.5001 + k as f32 * 0.002;
            meshed += usize::from(
                c.offer(6 + k, &code(&model, t), true, false)
                    .unwrap()
                    .is_some(),
            );
        }
        assert!(meshed >= 1, "a slow drift is meshed once it adds up");
        assert!(meshed < 100, "but not every frame: {meshed}");
    }

    #[test]
    fn threshold_zero_meshes_every_change() {
        let model = crate::model_io::load_default();
        let mut c = ShapeCadence::new(&*model, &car(), 0.0);
        for k in 0..4 {
            let m = c
                .offer(k, &code(&model, k as f32 * 1e-3), true, false)
                .unwrap();
            assert!(m.is_some(), "frame {k}");
        }
        assert!(c
            .offer(4, &code(&model, 3e-3), true, false)
            .unwrap()
            .is_none());
    }
}
