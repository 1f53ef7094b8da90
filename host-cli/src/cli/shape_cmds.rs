//! `sdftrack mesh`, `sdftrack shape-eval`, `sdftrack quantize`, and model loading.

use super::args::{MeshArgs, QuantizeArgs, RoundingArg, ShapeEvalArgs, ShapeSourceArg};
use super::output::{check_input, Staged};
use super::UsageError;
use anyhow::{bail, Context};
use sdftrack::model_io::{load_default, parse_model, read_model_file, DEFAULT_MODEL};
use sdftrack::shape_eval::decoder_mesh;
use sdftrack::sim::{TargetSource, TargetVehicle};
use sdftrack::train::{fit_code, FitOptions};
use sdftrack_core::model::DefaultMlp;
use sdftrack_core::rng::SplitMix64;
use std::path::Path;

/// The model of `--model`, or the shipped one, with its blob's CRC-32.
pub fn load_model(path: Option<&Path>) -> anyhow::Result<(Box<DefaultMlp>, u32)> {
    Ok(match path {
        Some(p) => {
            let (model, bytes) = read_model_file(p, parse_model)?;
            (model, blob_crc(&bytes))
        }
        None => (load_default(), blob_crc(DEFAULT_MODEL)),
    })
}

pub use sdftrack::model_io::blob_crc;

/// Dense surface points of a vehicle, in the model frame.
fn dense_model_points(v: &TargetVehicle, n: usize, seed: u64) -> Vec<[f32; 3]> {
    let s = v.model_scale();
    let mut rng = SplitMix64::new(seed);
    v.sample_surface(n, &mut rng)
        .into_iter()
        .map(|p| p.map(|c| c * s))
        .collect()
}

/// The inputs (`--model`) checked and the outputs staged, before any work.
fn stage(model: Option<&Path>, out: &Path, flag: &str) -> anyhow::Result<Staged> {
    let mut inputs = Vec::new();
    if let Some(m) = model {
        check_input("--model", m)?;
        inputs.push(("--model", m));
    }
    Staged::prepare(&inputs, &[(flag, out)])
}

pub fn mesh(a: MeshArgs) -> anyhow::Result<()> {
    let kind = a.out.extension().and_then(|e| e.to_str());
    if !a.contact_sheet && !matches!(kind, Some("ply" | "obj")) {
        bail!(
            "{}: the mesh file must end in .ply or .obj",
            a.out.display()
        );
    }
    let staged = stage(a.model.path(), &a.out, "--output")?;
    let (model, _) = load_model(a.model.path())?;
    if a.contact_sheet {
        sdftrack::shape_eval::contact_sheet_sources(
            &model,
            8,
            &a.source.sources(),
            staged.temp_path(0),
        )
        .map_err(|e| anyhow::anyhow!("{}: {e}", a.out.display()))?;
        return staged.commit();
    }
    let code = if a.shape == "mean" {
        model.mean_code
    } else {
        let i: u32 = a.shape.parse().with_context(|| {
            format!("--shape {:?}: expected \"mean\" or a shape index", a.shape)
        })?;
        let source = match a.source {
            ShapeSourceArg::Family => TargetSource::Family,
            ShapeSourceArg::Outside => TargetSource::Outside,
            ShapeSourceArg::Both => {
                return Err(UsageError(
                    "--source both: a single shape needs --source family or outside".into(),
                )
                .into())
            }
        };
        let pts = dense_model_points(&TargetVehicle::generate(source, i), 4000, 1);
        fit_code(&model, &pts, &FitOptions::default())
    };
    let m =
        decoder_mesh(&*model, &code, [0.5; 3], a.resolution).map_err(|e| anyhow::anyhow!("{e}"))?;
    let tmp = staged.temp_path(0);
    if kind == Some("ply") {
        m.write_ply(tmp)
    } else {
        m.write_obj(tmp)
    }
    .map_err(|e| anyhow::anyhow!("{}: {e}", a.out.display()))?;
    staged.commit()?;
    println!(
        "wrote {} ({} vertices, {} triangles, model frame)",
        a.out.display(),
        m.vertices.len(),
        m.triangles.len()
    );
    Ok(())
}

pub fn shape_eval(a: ShapeEvalArgs) -> anyhow::Result<()> {
    let (model, _) = load_model(a.model.path())?;
    let reports: Vec<_> = a
        .source
        .sources()
        .into_iter()
        .map(|s| sdftrack::shape_eval::shape_eval_source(&model, a.shapes, s))
        .collect();
    if !a.json.as_deref().is_some_and(super::is_stdout) {
        let tables: Vec<String> = reports.iter().map(|r| r.table()).collect();
        println!("{}", tables.join("\n"));
    }
    if let Some(path) = a.json.as_deref() {
        // One report per source, each naming its source.
        super::write_json(path, &serde_json::to_string_pretty(&reports)?)?;
    }
    Ok(())
}

/// The int8 model of `model`: calibrated on points over the model cube with the mean code and
/// 16 random codes around it (`sdftrack::quantize` defaults: int16 activations, 4x headroom).
pub fn quantize_model(
    model: &DefaultMlp,
) -> anyhow::Result<Box<sdftrack_core::model::DefaultQMlp>> {
    sdftrack::quantize::quantize_standard(model).map_err(|e| anyhow::anyhow!("{e}"))
}

pub fn quantize(a: QuantizeArgs) -> anyhow::Result<()> {
    use sdftrack::quantize::{quantize_standard_with, QuantizeOptions, WeightRounding};
    use sdftrack_core::model::quant::QMlp;
    let staged = stage(a.model.path(), &a.out, "--output")?;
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
