//! Bit-for-bit comparison of one case's values from two targets.

/// Mismatches shown per comparison.
const SHOWN: usize = 5;

/// Compares `other` against `reference`; `None` when identical, else a readable report of the
/// length difference and the first mismatches (index, both bit patterns and values).
pub fn diff(case: &str, reference: (&str, &[u32]), other: (&str, &[u32])) -> Option<String> {
    let (ref_name, a) = reference;
    let (other_name, b) = other;
    let mut report = String::new();
    if a.len() != b.len() {
        report += &format!(
            "case {case}: {ref_name} gave {} values, {other_name} gave {}\n",
            a.len(),
            b.len()
        );
    }
    let mismatches: Vec<usize> = a
        .iter()
        .zip(b.iter())
        .enumerate()
        .filter(|(_, (x, y))| x != y)
        .map(|(i, _)| i)
        .collect();
    if !mismatches.is_empty() {
        report += &format!(
            "case {case}: {} of {} values differ between {ref_name} and {other_name}; first:\n",
            mismatches.len(),
            a.len().min(b.len())
        );
        for &i in mismatches.iter().take(SHOWN) {
            let (x, y) = (a[i], b[i]);
            report += &format!(
                "  [{i}] {ref_name} {x:08x} ({:e})  {other_name} {y:08x} ({:e})\n",
                f32::from_bits(x),
                f32::from_bits(y)
            );
        }
    }
    (!report.is_empty()).then_some(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reports_only_real_differences() {
        assert_eq!(diff("c", ("a", &[1, 2]), ("b", &[1, 2])), None);
        let r = diff("c", ("a", &[1, 2, 3]), ("b", &[1, 5, 3])).unwrap();
        assert!(r.contains("1 of 3 values differ"), "{r}");
        assert!(r.contains("[1] a 00000002"), "{r}");
        let r = diff("c", ("a", &[1, 2]), ("b", &[1])).unwrap();
        assert!(r.contains("a gave 2 values, b gave 1"), "{r}");
        // -0.0 and 0.0 are equal as floats but not as bits.
        assert!(diff("c", ("a", &[0]), ("b", &[0x8000_0000])).is_some());
    }
}
