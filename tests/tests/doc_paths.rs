//! Every document path the repository cites exists: `docs/*.md` named in code, docs and
//! scripts, and the relative links of the Markdown files.

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the tests crate sits in the workspace")
        .to_path_buf()
}

/// Text files of the repository (sources, docs, scripts), build output and vendored
/// packages left out.
fn files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if p.is_dir() {
            if !matches!(
                name.as_str(),
                "target" | "node_modules" | ".git" | "www" | "pkg"
            ) {
                files(&p, out);
            }
        } else if [
            ".rs", ".md", ".toml", ".sh", ".py", ".mjs", ".js", ".html", "run",
        ]
        .iter()
        .any(|ext| name.ends_with(ext))
        {
            out.push(p);
        }
    }
}

/// `docs/NAME.ext` occurrences in a text.
fn doc_paths(text: &str) -> Vec<String> {
    let mut found = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find("docs/") {
        let tail = &rest[i..];
        let end = tail
            .find(|c: char| !(c.is_ascii_alphanumeric() || "_-./".contains(c)))
            .unwrap_or(tail.len());
        let cand = tail[..end].trim_end_matches('.');
        // Only a file name with an extension is a citation ("docs/" alone is prose).
        if cand.len() > "docs/".len() && cand.rsplit('/').next().is_some_and(|f| f.contains('.')) {
            found.push(cand.to_string());
        }
        rest = &rest[i + "docs/".len()..];
    }
    found
}

/// Relative link targets `](target)` of a Markdown text (no scheme, no pure anchors).
fn md_links(text: &str) -> Vec<String> {
    text.split("](")
        .skip(1)
        .filter_map(|t| t.split(')').next())
        .map(|t| t.split('#').next().unwrap_or("").trim().to_string())
        .filter(|t| !t.is_empty() && !t.contains("://") && !t.starts_with("mailto:"))
        .collect()
}

#[test]
fn every_cited_doc_exists() {
    let root = root();
    let mut all = Vec::new();
    files(&root, &mut all);
    assert!(
        all.len() > 50,
        "found only {} files under {}",
        all.len(),
        root.display()
    );
    let mut missing = Vec::new();
    let mut checked = 0;
    for f in &all {
        // This file's own examples are not citations.
        if f.ends_with("tests/tests/doc_paths.rs") {
            continue;
        }
        let Ok(text) = std::fs::read_to_string(f) else {
            continue;
        };
        for p in doc_paths(&text) {
            checked += 1;
            // A path cited from inside docs/ may be relative to it.
            let here = f.parent().unwrap_or(&root);
            if !root.join(&p).exists() && !here.join(&p).exists() {
                missing.push(format!(
                    "{}: {p}",
                    f.strip_prefix(&root).unwrap_or(f).display()
                ));
            }
        }
        if f.extension().is_some_and(|e| e == "md") {
            for l in md_links(&text) {
                checked += 1;
                let here = f.parent().unwrap_or(&root);
                if !here.join(&l).exists() {
                    missing.push(format!(
                        "{}: link {l}",
                        f.strip_prefix(&root).unwrap_or(f).display()
                    ));
                }
            }
        }
    }
    assert!(
        checked > 10,
        "only {checked} citations found: the scan is broken"
    );
    assert!(
        missing.is_empty(),
        "cited but missing:\n{}",
        missing.join("\n")
    );
}

#[test]
fn the_scanner_finds_citations_and_links() {
    assert_eq!(
        doc_paths("see docs/tracking.md. and `docs/a_b-c.png`, not docs/ alone"),
        ["docs/tracking.md", "docs/a_b-c.png"]
    );
    assert_eq!(
        md_links("[a](docs/metrics.md#part) [b](https://e.org) [c](../y.md) [d](#top)"),
        ["docs/metrics.md", "../y.md"]
    );
}
