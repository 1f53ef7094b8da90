//! The one interface the tracker uses, so it runs on the f32 or the quantised model alike.

use super::mlp::{CodeBias, Mlp, Scratch, SdfGrad, TILE};

/// A signed-distance decoder `f(p, z)` with latent size `L`, points in the model frame.
///
/// Per-code work (layer 1's latent half) is done once in [`SdfDecoder::prepare`]; the batched
/// calls then take the prepared code. Results for a point never depend on the batch it is in.
pub trait SdfDecoder<const L: usize> {
    /// Per-code precomputation (e.g. `W1z z + b1`).
    type Prepared;
    /// Working memory of the backward pass, owned by the caller (static memory).
    type Scratch;

    /// Fresh scratch.
    fn new_scratch() -> Self::Scratch;
    /// Precomputes what depends on the code only.
    fn prepare(&self, z: &[f32; L]) -> Self::Prepared;
    /// SDF values of a batch of points.
    fn eval(&self, code: &Self::Prepared, points: &[[f32; 3]], out: &mut [f32]);
    /// SDF values, df/dp and, when `dz` is given, df/dz for a batch of points.
    fn eval_grad(
        &self,
        code: &Self::Prepared,
        points: &[[f32; 3]],
        out: &mut [SdfGrad],
        dz: Option<&mut [[f32; L]]>,
        scratch: &mut Self::Scratch,
    );
    /// The mean of the trained codes (the starting code).
    fn mean_code(&self) -> [f32; L];

    /// The SDF value at one point.
    fn sdf(&self, code: &Self::Prepared, p: [f32; 3]) -> f32 {
        let mut out = [0.0f32; 1];
        self.eval(code, &[p], &mut out);
        out[0]
    }
}

impl<const L: usize, const H: usize> SdfDecoder<L> for Mlp<L, H> {
    type Prepared = CodeBias<H>;
    type Scratch = Scratch<H>;

    fn new_scratch() -> Self::Scratch {
        Scratch::new()
    }
    fn prepare(&self, z: &[f32; L]) -> CodeBias<H> {
        self.code_bias(z)
    }
    fn eval(&self, code: &CodeBias<H>, points: &[[f32; 3]], out: &mut [f32]) {
        self.forward_inline::<TILE>(code, points, out);
    }
    fn eval_grad(
        &self,
        code: &CodeBias<H>,
        points: &[[f32; 3]],
        out: &mut [SdfGrad],
        dz: Option<&mut [[f32; L]]>,
        scratch: &mut Scratch<H>,
    ) {
        self.backward_inline::<TILE>(code, points, out, dz, scratch);
    }
    fn mean_code(&self) -> [f32; L] {
        self.mean_code
    }
}
