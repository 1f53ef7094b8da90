//! `sdftrack mesh` and `sdftrack shape-eval`.

use super::args::{MeshArgs, ShapeEvalArgs, ShapeSourceArg};
use super::model_arg::{load_model, stage_with_model};
use super::UsageError;
use anyhow::{bail, Context};
use sdftrack::shape_eval::decoder_mesh;
use sdftrack::sim::{TargetSource, TargetVehicle};
use sdftrack::train::{fit_code, FitOptions};
use sdftrack_core::rng::SplitMix64;

/// Dense surface points of a vehicle, in the model frame.
fn dense_model_points(v: &TargetVehicle, n: usize, seed: u64) -> Vec<[f32; 3]> {
    let s = v.model_scale();
    let mut rng = SplitMix64::new(seed);
    v.sample_surface(n, &mut rng)
        .into_iter()
        .map(|p| p.map(|c| c * s))
        .collect()
}

pub fn mesh(a: MeshArgs) -> anyhow::Result<()> {
    let kind = a.out.extension().and_then(|e| e.to_str());
    if !a.contact_sheet && !matches!(kind, Some("ply" | "obj")) {
        bail!(
            "{}: the mesh file must end in .ply or .obj",
            a.out.display()
        );
    }
    let staged = stage_with_model(a.model.path(), &a.out, "--output")?;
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
