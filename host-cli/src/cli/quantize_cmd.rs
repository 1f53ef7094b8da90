//! `sdftrack quantize`: the int8 model of an f32 one.

use super::args::{QuantizeArgs, RoundingArg};
use super::model_arg::{load_model, stage_with_model};
use anyhow::Context;
use sdftrack::quantize::{quantize_standard_with, QuantizeOptions, WeightRounding};
use sdftrack_core::model::quant::QMlp;
use sdftrack_core::model::DefaultMlp;

/// The int8 model of `model`: calibrated on points over the model cube with the mean code and
/// 16 random codes around it (`sdftrack::quantize` defaults: int16 activations, 4x headroom).
pub fn quantize_model(
    model: &DefaultMlp,
) -> anyhow::Result<Box<sdftrack_core::model::DefaultQMlp>> {
    sdftrack::quantize::quantize_standard(model).map_err(|e| anyhow::anyhow!("{e}"))
}

pub fn quantize(a: QuantizeArgs) -> anyhow::Result<()> {
    let staged = stage_with_model(a.model.path(), &a.out, "--output")?;
    let (model, _) = load_model(a.model.path())?;
    let options = QuantizeOptions {
        rounding: match a.rounding {
            RoundingArg::Gptq => WeightRounding::Gptq,
            RoundingArg::Nearest => WeightRounding::Nearest,
        },
        ..QuantizeOptions::default()
    };
    let q = quantize_standard_with(&*model, &options).map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut blob = vec![0u8; QMlp::<64, 128>::BLOB_LEN];
    q.encode_blob(&mut blob)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    std::fs::write(staged.temp_path(0), &blob)
        .with_context(|| format!("{}: cannot write", a.out.display()))?;
    staged.commit()?;
    println!(
        "wrote {} ({} bytes, int8 weights; the f32 model is {} bytes)",
        a.out.display(),
        blob.len(),
        DefaultMlp::BLOB_LEN
    );
    Ok(())
}
