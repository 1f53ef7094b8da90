//! No module cycles: within each crate, the `use` graph between sibling modules (and their
//! descendants) has no cycle, so every module can be read after the ones it uses.
//!
//! A module is a source file (`a/b.rs` or `a/b/mod.rs` is `a::b`); test modules (`tests.rs`,
//! `*_tests.rs`, a trailing `#[cfg(test)] mod tests { .. }`) are left out. An edge `m -> t`
//! is a path `crate::..`, `super::..` or `self::..` in `m` (brace groups expanded) that names
//! module `t`; a module naming one of its own ancestors (a child using its parent's items) is
//! the normal shape of a Rust crate and not counted.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

type Module = Vec<String>;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the tests crate sits in the workspace")
        .to_path_buf()
}

/// The crates' source folders.
const CRATES: [&str; 7] = [
    "core/src",
    "log/src",
    "host-cli/src",
    "wasm/src",
    "python/src",
    "tests/xtask/src",
    "tests/firmware/src",
];

fn is_test_file(name: &str) -> bool {
    name == "tests.rs" || name.ends_with("_tests.rs")
}

/// Every module of the crate under `src` with its text (test modules left out).
fn modules(src: &Path) -> BTreeMap<Module, String> {
    fn walk(dir: &Path, src: &Path, out: &mut BTreeMap<Module, String>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let p = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            if p.is_dir() {
                walk(&p, src, out);
            } else if name.ends_with(".rs") && !is_test_file(&name) {
                let rel = p.strip_prefix(src).expect("below the source folder");
                let mut m: Module = rel
                    .with_extension("")
                    .iter()
                    .map(|c| c.to_string_lossy().into_owned())
                    .collect();
                if matches!(m.last().map(String::as_str), Some("mod" | "lib" | "main")) {
                    m.pop();
                }
                let text = std::fs::read_to_string(&p).expect("readable source");
                out.insert(m, text);
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(src, src, &mut out);
    out
}

/// The text without comments and without a trailing inline test module.
fn code_of(text: &str) -> String {
    let text = text
        .find("#[cfg(test)]\nmod tests {")
        .map_or(text, |i| &text[..i]);
    text.lines()
        .map(|l| l.find("//").map_or(l, |i| &l[..i]))
        .collect::<Vec<_>>()
        .join("\n")
}

fn is_ident(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

/// The paths a text names from `crate`, `super` or `self`, as segment lists: a brace group
/// `super::{a::X, b}` gives `super::a` and `super::b`.
fn paths(code: &str) -> Vec<Vec<String>> {
    let chars: Vec<char> = code.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let at_word_start = i == 0 || !is_ident(chars[i - 1]);
        let word: String = chars[i..].iter().take_while(|&&c| is_ident(c)).collect();
        if !at_word_start || !matches!(word.as_str(), "crate" | "super" | "self") {
            i += word.len().max(1);
            continue;
        }
        // Segments joined by `::`.
        let mut segs = vec![word.clone()];
        let mut j = i + word.len();
        loop {
            if chars.get(j) == Some(&':') && chars.get(j + 1) == Some(&':') {
                j += 2;
                let w: String = chars[j..].iter().take_while(|&&c| is_ident(c)).collect();
                if !w.is_empty() {
                    j += w.len();
                    segs.push(w);
                    continue;
                }
                if chars.get(j) == Some(&'{') {
                    for item in group_items(&chars, j + 1) {
                        let mut p = segs.clone();
                        p.push(item);
                        out.push(p);
                    }
                }
            }
            break;
        }
        if segs.len() > 1 {
            out.push(segs);
        }
        i = j.max(i + 1);
    }
    out
}

/// The first segment of each top-level item of the brace group opening before `start`.
fn group_items(chars: &[char], start: usize) -> Vec<String> {
    let mut items = Vec::new();
    let (mut depth, mut item_start) = (1, true);
    let mut k = start;
    while k < chars.len() && depth > 0 {
        let c = chars[k];
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            ',' if depth == 1 => item_start = true,
            c if c.is_whitespace() => {}
            _ if depth == 1 && item_start => {
                let w: String = chars[k..].iter().take_while(|&&c| is_ident(c)).collect();
                if !w.is_empty() {
                    items.push(w.clone());
                    k += w.len();
                    item_start = false;
                    continue;
                }
                item_start = false;
            }
            _ => {}
        }
        k += 1;
    }
    items
}

/// The module a path in `from` names (the longest module prefix), if any.
fn target(mods: &BTreeMap<Module, String>, from: &Module, path: &[String]) -> Option<Module> {
    let (mut base, mut rest): (Module, &[String]) = match path.first().map(String::as_str) {
        Some("crate") => (Vec::new(), &path[1..]),
        _ => (from.clone(), path),
    };
    while let Some(first) = rest.first() {
        match first.as_str() {
            "super" => {
                base.pop();
            }
            "self" => {}
            _ => break,
        }
        rest = &rest[1..];
    }
    for seg in rest {
        let mut next = base.clone();
        next.push(seg.clone());
        if !mods.contains_key(&next) {
            break;
        }
        base = next;
    }
    mods.contains_key(&base).then_some(base)
}

/// The module graph: edges to every named module that is not the module or an ancestor.
fn graph(mods: &BTreeMap<Module, String>) -> BTreeMap<Module, BTreeSet<Module>> {
    mods.iter()
        .map(|(m, text)| {
            let edges = paths(&code_of(text))
                .iter()
                .filter_map(|p| target(mods, m, p))
                .filter(|t| !m.starts_with(t))
                .collect();
            (m.clone(), edges)
        })
        .collect()
}

/// The strongly connected components with more than one module (Tarjan).
fn cycles(g: &BTreeMap<Module, BTreeSet<Module>>) -> Vec<Vec<Module>> {
    struct State<'g> {
        g: &'g BTreeMap<Module, BTreeSet<Module>>,
        index: BTreeMap<&'g Module, usize>,
        low: BTreeMap<&'g Module, usize>,
        stack: Vec<&'g Module>,
        on_stack: BTreeSet<&'g Module>,
        found: Vec<Vec<Module>>,
    }
    fn visit<'g>(s: &mut State<'g>, v: &'g Module) {
        let n = s.index.len();
        s.index.insert(v, n);
        s.low.insert(v, n);
        s.stack.push(v);
        s.on_stack.insert(v);
        for w in s.g.get(v).into_iter().flatten() {
            if !s.index.contains_key(w) {
                visit(s, w);
                let lw = s.low[w];
                let lv = s.low.get_mut(v).expect("visited");
                *lv = (*lv).min(lw);
            } else if s.on_stack.contains(w) {
                let iw = s.index[w];
                let lv = s.low.get_mut(v).expect("visited");
                *lv = (*lv).min(iw);
            }
        }
        if s.low[v] == s.index[v] {
            let mut comp = Vec::new();
            while let Some(w) = s.stack.pop() {
                s.on_stack.remove(w);
                comp.push(w.clone());
                if w == v {
                    break;
                }
            }
            if comp.len() > 1 {
                s.found.push(comp);
            }
        }
    }
    let mut s = State {
        g,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on_stack: BTreeSet::new(),
        found: Vec::new(),
    };
    for v in g.keys() {
        if !s.index.contains_key(v) {
            visit(&mut s, v);
        }
    }
    s.found
}

#[test]
fn no_crate_has_a_module_cycle() {
    let root = root();
    let mut report = Vec::new();
    let mut total = 0;
    for krate in CRATES {
        let mods = modules(&root.join(krate));
        assert!(!mods.is_empty(), "no modules under {krate}");
        total += mods.len();
        for comp in cycles(&graph(&mods)) {
            let names: Vec<String> = comp.iter().map(|m| m.join("::")).collect();
            report.push(format!("{krate}: {}", names.join(" <-> ")));
        }
    }
    assert!(total > 100, "found only {total} modules");
    assert!(report.is_empty(), "module cycles:\n{}", report.join("\n"));
}

#[test]
fn the_check_finds_a_cycle_and_reads_brace_groups() {
    let mods: BTreeMap<Module, String> = [
        (vec![], "mod a; mod b; mod c;".to_string()),
        (vec!["a".into()], "use super::{b::Thing, c};".to_string()),
        (vec!["b".into()], "fn f() { crate::a::g() }".to_string()),
        (
            vec!["c".into()],
            "// use crate::a;\nuse super::c::X;".to_string(),
        ),
    ]
    .into_iter()
    .collect();
    let g = graph(&mods);
    let a: Module = vec!["a".into()];
    let b: Module = vec!["b".into()];
    let c: Module = vec!["c".into()];
    assert_eq!(g[&a], [b.clone(), c.clone()].into_iter().collect());
    assert_eq!(g[&b], [a.clone()].into_iter().collect());
    // A comment does not count, nor a module naming itself; the root is everyone's ancestor.
    assert!(g[&c].is_empty());
    let found = cycles(&g);
    assert_eq!(found.len(), 1, "{found:?}");
    let comp: BTreeSet<Module> = found[0].iter().cloned().collect();
    assert_eq!(comp, [a, b].into_iter().collect());
}
