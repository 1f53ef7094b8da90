//! Parses the golden-value stream of the wasm and firmware runs.
//!
//! ```text
//! case NAME
//! 3f800000        one value per line, 8 hex digits
//! end NAME COUNT
//! ```
//! A line `error NAME` inside a case means the target could not run it.

use anyhow::{bail, Context, Result};
use std::collections::BTreeMap;

/// Values of each case, by name.
pub type CaseValues = BTreeMap<String, Vec<u32>>;

/// Parses a whole stream; `source` names the target in error messages.
pub fn parse(text: &str, source: &str) -> Result<CaseValues> {
    let mut cases = CaseValues::new();
    let mut current: Option<(String, Vec<u32>)> = None;
    for (i, line) in text.lines().enumerate() {
        let at = || format!("{source} output line {}", i + 1);
        let line = line.trim_end_matches('\r');
        if let Some(name) = line.strip_prefix("case ") {
            if let Some((open, _)) = &current {
                bail!("{}: case {name} starts inside case {open}", at());
            }
            current = Some((name.to_string(), Vec::new()));
        } else if let Some(rest) = line.strip_prefix("end ") {
            let Some((name, values)) = current.take() else {
                bail!("{}: `{line}` outside a case", at());
            };
            let (end_name, count) = rest
                .rsplit_once(' ')
                .with_context(|| format!("{}: malformed end line `{line}`", at()))?;
            let count: usize = count
                .parse()
                .with_context(|| format!("{}: bad count in `{line}`", at()))?;
            if end_name != name || count != values.len() {
                bail!(
                    "{}: `{line}` closes case {name} with {} values",
                    at(),
                    values.len()
                );
            }
            if cases.insert(name.clone(), values).is_some() {
                bail!("{}: case {name} appears twice", at());
            }
        } else if let Some(name) = line.strip_prefix("error ") {
            bail!("{}: {source} could not run case {name}", at());
        } else if let Some((_, values)) = current.as_mut() {
            if line.len() != 8 {
                bail!("{}: expected 8 hex digits, got `{line}`", at());
            }
            let v = u32::from_str_radix(line, 16)
                .with_context(|| format!("{}: expected 8 hex digits, got `{line}`", at()))?;
            values.push(v);
        } else if !line.trim().is_empty() {
            bail!("{}: unexpected `{line}` outside a case", at());
        }
    }
    if let Some((name, values)) = current {
        bail!(
            "{source} output ends inside case {name} after {} values (crashed or timed out?)",
            values.len()
        );
    }
    Ok(cases)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_cases_and_checks_counts() {
        let ok = parse(
            "case a\n3f800000\n00000001\nend a 2\ncase b\nend b 0\n",
            "t",
        )
        .unwrap();
        assert_eq!(ok["a"], vec![0x3f80_0000, 1]);
        assert!(ok["b"].is_empty());
        assert!(parse("case a\n3f800000\nend a 2\n", "t").is_err());
        assert!(parse("case a\n3f80000\nend a 1\n", "t").is_err());
        assert!(parse("case a\nzzzzzzzz\nend a 1\n", "t").is_err());
        assert!(parse("case a\n3f800000\n", "t").is_err());
        assert!(parse("case a\nerror a\nend a 0\n", "t").is_err());
        assert!(parse("hello\n", "t").is_err());
    }
}
