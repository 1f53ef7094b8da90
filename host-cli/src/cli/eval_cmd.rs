//! `sdftrack eval`: the paper's tables over a suite.

use super::args::EvalArgs;
use super::model_arg::load_model;
use super::output::{check_input, Staged};
use super::progress::bar;
use super::{is_stdout, UsageError};
use anyhow::{bail, Context};
use rayon::prelude::*;
use sdftrack::eval::{
    assign_difficulty, pool, run_config, standard_configs, GroupScores, TrackletInfo, TrackletScore,
};
use sdftrack::log::{read_tracklet_file, ReadOptions, Tracklet};
use sdftrack::sim::Difficulty;
use sdftrack_core::metrics::SuccessPrecision;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

/// Reads every `*.mcap` of a folder, sorted by file name.
pub fn load_suite(dir: &Path) -> anyhow::Result<Vec<(String, Tracklet)>> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot read the suite folder", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    files.sort();
    if files.is_empty() {
        bail!("{}: no .mcap files in the suite folder", dir.display());
    }
    files
        .par_iter()
        .map(|p| {
            let t = read_tracklet_file(p, &ReadOptions::default())?;
            Ok((
                p.file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default(),
                t,
            ))
        })
        .collect()
}

struct Row {
    name: String,
    subset: usize,
    scores: Vec<TrackletScore>,
    groups: BTreeMap<&'static str, GroupScores>,
}

/// The groups every row is pooled over: the difficulty split, then the background and the
/// target's shape source.
const GROUPS: [&str; 10] = [
    "all",
    "easy",
    "medium",
    "hard",
    "synthetic",
    "real",
    "family",
    "outside",
    "real hard",
    "recorded",
];

fn in_group(g: &str, i: &TrackletInfo) -> bool {
    match g {
        "all" => true,
        "easy" | "medium" | "hard" => i.difficulty.map(Difficulty::name) == Some(g),
        "synthetic" | "real" => i.background == g,
        "family" | "outside" => i.shape_source == g,
        "real hard" => i.background == "real" && i.difficulty == Some(Difficulty::Hard),
        "recorded" => i.background == "recorded",
        _ => false,
    }
}

fn groups(scores: &[TrackletScore], infos: &[TrackletInfo]) -> BTreeMap<&'static str, GroupScores> {
    GROUPS
        .iter()
        .map(|&g| {
            (
                g,
                pool(scores.iter().filter(|s| in_group(g, &infos[s.index]))),
            )
        })
        .collect()
}

/// The files `eval` writes into `--output`, in the order they are staged.
const REPORT_FILES: [&str; 6] = [
    "report.md",
    "report.json",
    "success.png",
    "precision.png",
    "distance.png",
    "adaptation.png",
];

/// The staged report files, and the `--output` folder when this run created it: dropped without
/// a commit, the temporary files go and then the folder (when empty), so a command that fails
/// leaves nothing behind.
struct Reports {
    staged: Option<Staged>,
    created: Option<std::path::PathBuf>,
}

impl Reports {
    fn staged(&mut self) -> anyhow::Result<&mut Staged> {
        self.staged
            .as_mut()
            .ok_or_else(|| anyhow::anyhow!("the reports are already written"))
    }

    fn commit(&mut self) -> anyhow::Result<()> {
        if let Some(s) = self.staged.take() {
            s.commit()?;
        }
        self.created = None;
        Ok(())
    }
}

impl Drop for Reports {
    fn drop(&mut self) {
        drop(self.staged.take());
        if let Some(p) = self.created.take() {
            let _ = std::fs::remove_dir(p);
        }
    }
}

/// `--json PATH` when it names a file (not "-", stdout).
fn json_file(a: &EvalArgs) -> Option<&Path> {
    a.json.as_deref().filter(|p| !is_stdout(p))
}

/// Checks the inputs and the report files before any work, and stages the files (see
/// `output.rs`); creates `--output` when it is not there.
fn stage_outputs(a: &EvalArgs) -> anyhow::Result<Reports> {
    let mut inputs: Vec<(&str, &Path)> = Vec::new();
    for (flag, p) in [
        ("--model", a.model.path()),
        ("--int8-model", a.int8_model.as_deref()),
    ] {
        if let Some(p) = p {
            check_input(flag, p)?;
            inputs.push((flag, p));
        }
    }
    let suite_files: Vec<std::path::PathBuf> = a
        .suite
        .as_deref()
        .and_then(|s| std::fs::read_dir(s).ok())
        .map(|d| {
            d.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
                .collect()
        })
        .unwrap_or_default();
    for p in &suite_files {
        inputs.push(("--suite", p));
    }
    let created = match std::fs::symlink_metadata(&a.out) {
        Ok(m) if m.is_dir() || (m.file_type().is_symlink() && a.out.is_dir()) => None,
        Ok(_) => bail!("--output {}: is not a folder", a.out.display()),
        Err(_) => {
            std::fs::create_dir_all(&a.out).with_context(|| {
                format!("--output {}: cannot create the folder", a.out.display())
            })?;
            Some(a.out.clone())
        }
    };
    let mut reports = Reports {
        staged: None,
        created,
    };
    let paths: Vec<std::path::PathBuf> = REPORT_FILES.iter().map(|f| a.out.join(f)).collect();
    let mut outputs: Vec<(&str, &Path)> = paths.iter().map(|p| ("--output", p.as_path())).collect();
    // A `--json` file is staged last, after the report files.
    if let Some(p) = json_file(a) {
        outputs.push(("--json", p));
    }
    reports.staged = Some(Staged::prepare(&inputs, &outputs)?);
    Ok(reports)
}

pub fn run(a: EvalArgs) -> anyhow::Result<()> {
    if let Some(dir) = a.results.as_deref() {
        return run_results(&a, dir);
    }
    let Some(suite_dir) = a.suite.as_deref() else {
        return Err(UsageError(
            "give --suite DIR (tracklets to track) or --results DIR (outputs of sdftrack batch)"
                .into(),
        )
        .into());
    };
    let reports = stage_outputs(&a)?;
    let suite = load_suite(suite_dir)?;
    let (model, _) = load_model(a.model.path())?;
    let qmodel = match (&a.int8_model, a.model.path()) {
        (Some(p), _) => sdftrack::model_io::load_qmodel_file(p)?,
        (None, None) => sdftrack::model_io::load_default_qmodel(),
        (None, Some(_)) => super::quantize_cmd::quantize_model(&model)?,
    };
    let device = match &a.device_model {
        Some(p) => sdftrack::model_io::read_model_file(p, sdftrack::model_io::parse_qmodel_dims)?.0,
        None => sdftrack::model_io::load_device_qmodel(),
    };
    let mut infos: Vec<TrackletInfo> = suite
        .iter()
        .map(|(n, t)| sdftrack::eval::tracklet_info(n, t, sdftrack::sim::TARGET_ID))
        .collect();
    assign_difficulty(&mut infos);
    let mut configs = standard_configs(a.paper_subset);
    for c in &mut configs {
        c.subset *= a.every.max(1);
        c.score_shape = !a.no_shape;
    }
    if !a.only.is_empty() {
        let unknown: Vec<&String> = a
            .only
            .iter()
            .filter(|o| !configs.iter().any(|c| &&c.name == o))
            .collect();
        configs.retain(|c| a.only.iter().any(|o| o == &c.name));
        if configs.is_empty() || !unknown.is_empty() {
            bail!(
                "--only: no row named {}; rows are: {}",
                unknown
                    .iter()
                    .map(|u| format!("{u:?}"))
                    .collect::<Vec<_>>()
                    .join(", "),
                standard_configs(1)
                    .iter()
                    .map(|c| c.name.clone())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
    let total: usize = configs
        .iter()
        .map(|c| suite.len().div_ceil(c.subset.max(1)))
        .sum();
    let pb = bar(total as u64, "eval");
    let mut rows = Vec::new();
    // Without a terminal (a log file, CI) the bar is hidden: one line per row instead.
    let log_rows = !std::io::IsTerminal::is_terminal(&std::io::stderr());
    for (k, c) in configs.iter().enumerate() {
        pb.set_message(c.name.clone());
        let started = std::time::Instant::now();
        let scores = run_config(c, &model, &qmodel, &device, &suite, &|| pb.inc(1));
        let groups = groups(&scores, &infos);
        if log_rows {
            let all = groups.get("all");
            eprintln!(
                "eval: row {}/{} \"{}\": {} tracklets in {:.0} s, Success {:.1}",
                k + 1,
                configs.len(),
                c.name,
                scores.len(),
                started.elapsed().as_secs_f64(),
                all.map_or(f64::NAN, |s| s.success)
            );
        }
        rows.push(Row {
            name: c.name.clone(),
            subset: c.subset,
            scores,
            groups,
        });
    }
    pb.finish_and_clear();
    write_reports(&a, &rows, &infos, reports)
}

/// `eval --results DIR`: the finished outputs of `sdftrack batch` scored as `eval` scores the
/// runs it tracks itself, one row, without tracking anything.
fn run_results(a: &EvalArgs, dir: &Path) -> anyhow::Result<()> {
    use sdftrack::batch::{load_results, read_result_log, score_result, BatchModel};
    let reports = stage_outputs(a)?;
    let results = load_results(dir)?;
    let first = &results[0];
    let model = if a.no_shape {
        // Not used for the tracking scores.
        BatchModel::load(None)?
    } else {
        match a.model.path() {
            Some(p) => {
                let m = BatchModel::load(Some(p))?;
                if m.crc != first.model_crc {
                    bail!(
                        "--model {}: its CRC-32 is {:08x}, but {} was tracked with model {:08x}; give that model (or --no-shape)",
                        p.display(),
                        m.crc,
                        first.path.display(),
                        first.model_crc
                    );
                }
                m
            }
            None => BatchModel::shipped_with_crc(first.model_crc).with_context(|| {
                format!(
                    "{} was tracked with model {:08x}, not a shipped one: give it with --model (or --no-shape)",
                    first.path.display(),
                    first.model_crc
                )
            })?,
        }
    };
    let total = first.manifest_entries.max(results.len());
    eprintln!(
        "eval: {} finished result(s) of {total} manifest entries in {}",
        results.len(),
        dir.display()
    );
    let logs: Vec<Tracklet> = results
        .par_iter()
        .map(|r| read_result_log(r).with_context(|| format!("the log of {}", r.path.display())))
        .collect::<anyhow::Result<_>>()?;
    let mut infos: Vec<TrackletInfo> = results
        .iter()
        .zip(&logs)
        .map(|(r, t)| sdftrack::eval::tracklet_info(&r.name, t, &r.run.track_id))
        .collect();
    assign_difficulty(&mut infos);
    let pb = bar(results.len() as u64, "eval");
    let scores: Vec<TrackletScore> = results
        .par_iter()
        .zip(logs.par_iter())
        .enumerate()
        .map(|(i, (r, t))| {
            let s = score_result(i, r, t, &model.model, !a.no_shape);
            pb.inc(1);
            s
        })
        .collect();
    pb.finish_and_clear();
    let groups = groups(&scores, &infos);
    let rows = vec![Row {
        name: format!("batch results ({})", first.label),
        subset: 1,
        scores,
        groups,
    }];
    write_reports(a, &rows, &infos, reports)
}

/// Writes report.md, report.json and the plots into `--output` (staged: all or none) and prints
/// the report.
fn write_reports(
    a: &EvalArgs,
    rows: &[Row],
    infos: &[TrackletInfo],
    mut reports: Reports,
) -> anyhow::Result<()> {
    let report = markdown(rows, infos);
    let json = json_report(rows, infos);
    let staged = reports.staged()?;
    write_file(staged, 0, report.as_bytes())?;
    write_file(staged, 1, serde_json::to_string_pretty(&json)?.as_bytes())?;
    let written = plots(rows, infos, &|name| {
        let i = REPORT_FILES.iter().position(|f| *f == name).unwrap_or(0);
        staged.temp_path(i).to_path_buf()
    })?;
    for (i, name) in REPORT_FILES.iter().enumerate().skip(2) {
        if !written.contains(name) {
            staged.discard(i);
        }
    }
    let json_text = serde_json::to_string_pretty(&json)?;
    if json_file(a).is_some() {
        write_file(staged, REPORT_FILES.len(), json_text.as_bytes())?;
    }
    reports.commit()?;
    if a.json.as_deref().is_some_and(is_stdout) {
        println!("{json_text}");
    } else {
        println!("{report}");
        eprintln!(
            "wrote {}/report.md, report.json and the PNG plots",
            a.out.display()
        );
    }
    Ok(())
}

/// Writes staged output `i` (synced: it is renamed into place at the commit).
fn write_file(staged: &Staged, i: usize, bytes: &[u8]) -> anyhow::Result<()> {
    let mut f = staged.file(i)?;
    f.write_all(bytes)
        .and_then(|_| f.sync_all())
        .with_context(|| format!("{}: cannot write", staged.target(i).display()))
}

fn subset_note(r: &Row, n: usize) -> String {
    if r.subset > 1 {
        format!(
            " (every {}th tracklet, {} of {n})",
            r.subset,
            r.scores.len()
        )
    } else {
        String::new()
    }
}

/// `v` with `digits` decimals, or "-" for a missing (non-finite) value.
fn fixed(v: f64, digits: usize) -> String {
    if v.is_finite() {
        format!("{v:.digits$}")
    } else {
        "-".into()
    }
}

fn f1(v: f64) -> String {
    fixed(v, 1)
}

fn f2(v: f64) -> String {
    fixed(v, 2)
}

/// `a / b`, one decimal each (Success / Precision, Accuracy / Robustness).
fn slash(a: f64, b: f64) -> String {
    format!("{} / {}", f1(a), f1(b))
}

/// One table line a configuration: its name (and the subset it ran on), then its cells.
fn config_rows(s: &mut String, rows: &[Row], n: usize, cells: impl Fn(&Row) -> Vec<String>) {
    for r in rows {
        let _ = writeln!(
            s,
            "| {}{} | {} |",
            r.name,
            subset_note(r, n),
            cells(r).join(" | ")
        );
    }
}

/// The distance bins of a row: 10 m bins by the tracklet's mean distance.
fn distance_bins(r: &Row, infos: &[TrackletInfo]) -> Vec<(u32, GroupScores)> {
    let mut bins: BTreeMap<u32, Vec<&TrackletScore>> = BTreeMap::new();
    for s in &r.scores {
        bins.entry((infos[s.index].mean_distance / 10.0) as u32)
            .or_default()
            .push(s);
    }
    bins.into_iter().map(|(b, v)| (b * 10, pool(v))).collect()
}

fn markdown(rows: &[Row], infos: &[TrackletInfo]) -> String {
    let n = infos.len();
    let count = |d: Difficulty| infos.iter().filter(|i| i.difficulty == Some(d)).count();
    let mut s = String::new();
    let _ = writeln!(s, "# sdftrack evaluation\n\n{n} tracklets: {} easy, {} medium, {} hard (LiDAR_SOT split by mean object points in the first 10 frames).\n", count(Difficulty::Easy), count(Difficulty::Medium), count(Difficulty::Hard));
    let _ = writeln!(s, "## Success / Precision\n\n| configuration | All | Easy | Medium | Hard | frames/s | iterations/frame |\n|---|---|---|---|---|---|---|");
    config_rows(&mut s, rows, n, |r| {
        let g = |k: &str| slash(r.groups[k].success, r.groups[k].precision);
        vec![
            g("all"),
            g("easy"),
            g("medium"),
            g("hard"),
            f1(r.groups["all"].fps),
            f1(r.groups["all"].iterations),
        ]
    });
    let count_in = |g: &str| infos.iter().filter(|i| in_group(g, i)).count();
    let _ = writeln!(
        s,
        "\n## By background and target shape (Success / Precision)\n\nsynthetic: simulated scenes; real: simulated targets in recorded scans; family: held-out shapes of the training family; outside: vehicles built another way.\n\n| configuration | synthetic ({}) | real ({}) | real, hard ({}) | family ({}) | outside ({}) |\n|---|---|---|---|---|---|",
        count_in("synthetic"),
        count_in("real"),
        count_in("real hard"),
        count_in("family"),
        count_in("outside")
    );
    config_rows(&mut s, rows, n, |r| {
        let g = |k: &str| match r.groups.get(k) {
            Some(v) if v.tracklets > 0 => slash(v.success, v.precision),
            _ => "-".to_string(),
        };
        ["synthetic", "real", "real hard", "family", "outside"]
            .map(g)
            .to_vec()
    });
    let _ = writeln!(s, "\n## Accuracy / Robustness\n\n| configuration | All | Easy | Medium | Hard |\n|---|---|---|---|---|");
    config_rows(&mut s, rows, n, |r| {
        let g = |k: &str| slash(r.groups[k].accuracy, r.groups[k].robustness);
        ["all", "easy", "medium", "hard"].map(g).to_vec()
    });
    let _ = writeln!(s, "\n## Shape: ACD (m^2 x100) / Recall@0.2 m (%)\n\n| configuration | vs true surface | vs aggregated GT points |\n|---|---|---|");
    config_rows(&mut s, rows, n, |r| {
        let g = &r.groups["all"];
        vec![
            format!("{} / {}", f2(g.acd), f1(g.recall)),
            format!("{} / {}", f2(g.acd_points), f1(g.recall_points)),
        ]
    });
    let _ = writeln!(s, "\n## Adaptation curve (shape adapted in the first N frames)\n\n| frames adapted | Success | Precision | ACD x100 | Recall |\n|---|---|---|---|---|");
    for (label, name) in [
        ("0 (initial code)", "adapt first 0"),
        ("1", "adapt first 1"),
        ("5", "adapt first 5"),
        ("10", "adapt first 10"),
        ("all", "full (fast)"),
    ] {
        if let Some(r) = rows.iter().find(|r| r.name == name) {
            let g = &r.groups["all"];
            let _ = writeln!(
                s,
                "| {label} | {} | {} | {} | {} |",
                f1(g.success),
                f1(g.precision),
                f2(g.acd),
                f1(g.recall)
            );
        }
    }
    let _ = writeln!(s, "\n## By distance (10 m bins, Success / Precision)\n");
    let bins: Vec<u32> = {
        let mut b: Vec<u32> = infos
            .iter()
            .map(|i| (i.mean_distance / 10.0) as u32 * 10)
            .collect();
        b.sort_unstable();
        b.dedup();
        b
    };
    let _ = write!(s, "| configuration |");
    for b in &bins {
        let _ = write!(s, " {b}-{} m |", b + 10);
    }
    let _ = writeln!(s, "\n|---|{}", "---|".repeat(bins.len()));
    for r in rows
        .iter()
        .filter(|r| r.subset == 1 && !r.name.starts_with("adapt"))
    {
        let db = distance_bins(r, infos);
        let _ = write!(s, "| {} |", r.name);
        for b in &bins {
            match db.iter().find(|(k, _)| k == b) {
                Some((_, g)) => {
                    let _ = write!(s, " {} |", slash(g.success, g.precision));
                }
                None => s.push_str(" - |"),
            }
        }
        s.push('\n');
    }
    s
}

fn group_json(g: &GroupScores) -> Value {
    json!({
        "tracklets": g.tracklets, "frames": g.frames,
        "success": g.success, "precision": g.precision, "accuracy": g.accuracy, "robustness": g.robustness,
        "acd": g.acd, "recall": g.recall, "acd_points": g.acd_points, "recall_points": g.recall_points, "fps": g.fps,
        "iterations_per_frame": g.iterations,
    })
}

fn json_report(rows: &[Row], infos: &[TrackletInfo]) -> Value {
    let mut runs = serde_json::Map::new();
    for r in rows {
        let mut o = serde_json::Map::new();
        for (k, g) in &r.groups {
            o.insert((*k).to_string(), group_json(g));
        }
        o.insert("subset_every".into(), json!(r.subset));
        // Each tracklet's own scores, to find the ones a change won or lost.
        o.insert(
            "per_tracklet".into(),
            json!(r
                .scores
                .iter()
                .map(|s| {
                    let mut g = group_json(&pool(std::iter::once(s)));
                    g["name"] = json!(infos.get(s.index).map(|i| i.name.clone()));
                    g
                })
                .collect::<Vec<_>>()),
        );
        o.insert(
            "distance_bins".into(),
            json!(distance_bins(r, infos)
                .iter()
                .map(|(b, g)| json!({"from_m": b, "scores": group_json(g)}))
                .collect::<Vec<_>>()),
        );
        runs.insert(r.name.clone(), Value::Object(o));
    }
    json!({ "runs": runs, "tracklets": infos })
}

fn curve_of(r: &Row, success: bool) -> Vec<(f64, f64)> {
    let mut sp = SuccessPrecision::new();
    for s in &r.scores {
        for (&i, &d) in s.ious.iter().zip(s.dists.iter()) {
            sp.push(i, d);
        }
    }
    let c = if success {
        sp.success_curve()
    } else {
        sp.precision_curve()
    };
    c.iter().map(|&(x, y)| (f64::from(x), y)).collect()
}

/// Draws the plots into `path_of(file name)`; returns the names of those drawn.
fn plots(
    rows: &[Row],
    infos: &[TrackletInfo],
    path_of: &dyn Fn(&str) -> std::path::PathBuf,
) -> anyhow::Result<Vec<&'static str>> {
    let mut written = Vec::new();
    // A plot whose rows were not run (e.g. `--only` picked other rows) is skipped.
    let mut line_plot =
        |series: &[(&str, &[(f64, f64)])], title: &str, x: &str, y: &str, file: &'static str| {
            if series
                .iter()
                .all(|(_, pts)| pts.iter().all(|p| !p.1.is_finite()))
            {
                return Ok(());
            }
            sdftrack::plot::line_plot(series, title, x, y, path_of(file))?;
            written.push(file);
            Ok::<(), sdftrack::plot::PlotError>(())
        };
    let main: Vec<&Row> = rows
        .iter()
        .filter(|r| !r.name.starts_with("adapt"))
        .collect();
    for (success, file, title, xl) in [
        (true, "success.png", "Success plot", "IoU threshold"),
        (
            false,
            "precision.png",
            "Precision plot",
            "distance threshold (m)",
        ),
    ] {
        let curves: Vec<(String, Vec<(f64, f64)>)> = main
            .iter()
            .map(|r| (r.name.clone(), curve_of(r, success)))
            .collect();
        let series: Vec<(&str, &[(f64, f64)])> = curves
            .iter()
            .map(|(n, c)| (n.as_str(), c.as_slice()))
            .collect();
        line_plot(&series, title, xl, "fraction of frames", file)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    // Fig. 7: Success by 10 m distance bin (bin centres on the x axis).
    let bins: Vec<(String, Vec<(f64, f64)>)> = main
        .iter()
        .filter(|r| r.subset == 1)
        .map(|r| {
            (
                r.name.clone(),
                distance_bins(r, infos)
                    .iter()
                    .map(|(b, g)| (f64::from(*b) + 5.0, g.success))
                    .collect(),
            )
        })
        .collect();
    let series: Vec<(&str, &[(f64, f64)])> = bins
        .iter()
        .map(|(n, c)| (n.as_str(), c.as_slice()))
        .collect();
    line_plot(
        &series,
        "Success by distance",
        "target distance (m, 10 m bins)",
        "Success",
        "distance.png",
    )
    .map_err(|e| anyhow::anyhow!("{e}"))?;
    let adapt: Vec<(f64, &Row)> = [
        (0.0, "adapt first 0"),
        (1.0, "adapt first 1"),
        (5.0, "adapt first 5"),
        (10.0, "adapt first 10"),
        (100.0, "full (fast)"),
    ]
    .iter()
    .filter_map(|(x, n)| rows.iter().find(|r| r.name == *n).map(|r| (*x, r)))
    .collect();
    if adapt.len() > 1 {
        let succ: Vec<(f64, f64)> = adapt
            .iter()
            .map(|(x, r)| (*x, r.groups["all"].success))
            .collect();
        let acd: Vec<(f64, f64)> = adapt
            .iter()
            .map(|(x, r)| (*x, 10.0 * r.groups["all"].acd))
            .collect();
        let series: [(&str, &[(f64, f64)]); 2] = [("Success", &succ), ("ACD x1000", &acd)];
        line_plot(
            &series,
            "Adaptation curve (100 = every frame)",
            "frames with shape adaptation",
            "score",
            "adaptation.png",
        )
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    Ok(written)
}
