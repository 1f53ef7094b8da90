//! One type for the two trackers a preset may name: sdftrack's own ([`Tracker`]) for
//! `Solver::Fast`, the paper's loop ([`PaperTracker`]) for `Solver::Paper`. The command, the
//! browser build and the Python bindings all hold an [`Engine`], so a preset means the same
//! loop in each of them.

use super::{FrameResult, ObjectState, PaperTracker, Solver, Tracker, TrackerConfig};
use crate::geometry::{BoundingBox, Pose};
use crate::model::SdfDecoder;

/// The tracker of a preset. Its size is the larger of the two (488,088 bytes with the
/// paper's sets): keep it in a `Box`.
#[allow(clippy::large_enum_variant)]
pub enum Engine<'m, D, const L: usize, const P: usize, const N: usize, const S: usize>
where
    D: SdfDecoder<L>,
{
    /// sdftrack's tracker.
    Own(Tracker<'m, D, L, P, N, S>),
    /// The paper's loop.
    Paper(PaperTracker<'m, D, L>),
}

impl<D: SdfDecoder<L>, const L: usize, const P: usize, const N: usize, const S: usize>
    core::fmt::Debug for Engine<'_, D, L, P, N, S>
{
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Own(t) => t.fmt(f),
            Self::Paper(t) => t.fmt(f),
        }
    }
}

macro_rules! both {
    ($self:expr, $t:ident => $body:expr) => {
        match $self {
            Engine::Own($t) => $body,
            Engine::Paper($t) => $body,
        }
    };
}

impl<'m, D: SdfDecoder<L>, const L: usize, const P: usize, const N: usize, const S: usize>
    Engine<'m, D, L, P, N, S>
{
    /// The tracker `config.solver` names.
    pub fn new(model: &'m D, config: TrackerConfig) -> Self {
        match config.solver {
            Solver::Fast => Self::Own(Tracker::new(model, config)),
            Solver::Paper => Self::Paper(PaperTracker::new(model, config)),
        }
    }

    /// Frame 0 with its given box.
    pub fn init(&mut self, first_box: &BoundingBox, points: &[[f32; 3]]) -> FrameResult {
        both!(self, t => t.init(first_box, points))
    }

    /// One more frame; `detection` is used by sdftrack's tracker only (the paper's loop
    /// as run here takes none).
    pub fn step(&mut self, points: &[[f32; 3]], detection: Option<&BoundingBox>) -> FrameResult {
        match self {
            Self::Own(t) => t.step(points, detection),
            Self::Paper(t) => t.step(points),
        }
    }

    /// The last frame's points at the solved pose (object frame).
    pub fn object_points(&self) -> &[[f32; 3]] {
        both!(self, t => t.object_points())
    }

    /// The object's pose, code, box size and model scale.
    pub fn state(&self) -> &ObjectState<L> {
        both!(self, t => t.state())
    }

    /// The current shape code.
    pub fn code(&self) -> &[f32; L] {
        &self.state().code
    }

    /// The current pose.
    pub fn pose(&self) -> Pose {
        self.state().pose
    }

    /// The box size (the first frame's).
    pub fn size(&self) -> [f32; 3] {
        self.state().size
    }

    /// Object-to-model scale.
    pub fn model_scale(&self) -> f32 {
        self.state().scale
    }

    /// The settings.
    pub fn config(&self) -> &TrackerConfig {
        both!(self, t => t.config())
    }

    /// Frames tracked since `init`.
    pub fn frame_index(&self) -> u32 {
        both!(self, t => t.frame_index())
    }

    /// Calls `f` with each point the shape was adapted to (object frame): the history's
    /// voxels, or the paper's aggregated points.
    pub fn for_each_history_point(&self, mut f: impl FnMut([f32; 3])) {
        match self {
            Self::Own(t) => t.history().points().for_each(f),
            Self::Paper(t) => t.aggregated().iter().for_each(|&p| f(p)),
        }
    }
}

/// The engine with [`DefaultTracker`](super::DefaultTracker)'s capacities.
pub type DefaultEngine<'m, D> = Engine<'m, D, 64, 512, 4096, 8192>;
