//! A built-in 5x7 bitmap font: digits, upper-case letters and common symbols.
//!
//! Lower-case letters are drawn as their capitals (a 7-row cell has no room for descenders);
//! any other character is drawn as `?`.

/// Glyph cell width in pixels (at scale 1), without spacing.
pub const GLYPH_W: u32 = 5;
/// Glyph cell height in pixels (at scale 1).
pub const GLYPH_H: u32 = 7;
/// Horizontal advance per character (glyph plus one column of spacing).
pub const ADVANCE: u32 = GLYPH_W + 1;

/// The font's bitmaps (`font.txt`): a line with the character (`space` for the blank), then
/// seven rows of five pixels, top first, `#` set and `.` clear; lines starting `# ` are
/// comments, and blank lines part glyphs. It is parsed at compile time: a malformed
/// file fails the build.
const FONT: &[u8] = include_bytes!("font.txt");
/// How many glyphs `font.txt` holds.
const GLYPHS: usize = parse(FONT, None).0;
/// The glyphs, in the file's order, each with its seven rows (bit 4 the leftmost pixel).
const TABLE: [(u8, [u8; 7]); GLYPHS] = table();

/// Walks the font: the number of glyphs, and glyph `want`'s character and rows if asked.
const fn parse(f: &[u8], want: Option<usize>) -> (usize, u8, [u8; 7]) {
    let mut at = 0;
    let mut n = 0;
    let mut found = (0, [0; 7]);
    while at < f.len() {
        let end = line_end(f, at);
        let len = end - at;
        if len == 0 || len >= 2 && f[at] == b'#' && f[at + 1] == b' ' {
            // A blank line, or a comment (no glyph line holds a space).
            at = end + 1;
            continue;
        }
        let c = if len == 5 && is_word(f, at, b"space") {
            b' '
        } else if len == 1 {
            f[at]
        } else {
            panic!("font.txt: a glyph must start with its character on a line of its own");
        };
        at = end + 1;
        let mut rows = [0u8; 7];
        let mut r = 0;
        while r < 7 {
            let end = line_end(f, at);
            assert!(end - at == 5, "font.txt: a glyph row is five pixels");
            let mut i = 0;
            while i < 5 {
                rows[r] = rows[r] << 1
                    | match f[at + i] {
                        b'#' => 1,
                        b'.' => 0,
                        _ => panic!("font.txt: a pixel is `#` or `.`"),
                    };
                i += 1;
            }
            at = end + 1;
            r += 1;
        }
        if let Some(w) = want {
            if w == n {
                found = (c, rows);
            }
        }
        n += 1;
    }
    (n, found.0, found.1)
}

/// The end of the line starting at `at` (the index of its newline, or the file's length).
const fn line_end(f: &[u8], mut at: usize) -> usize {
    while at < f.len() && f[at] != b'\n' {
        at += 1;
    }
    at
}

/// Whether `f` holds `word` at `at`.
const fn is_word(f: &[u8], at: usize, word: &[u8]) -> bool {
    let mut i = 0;
    while i < word.len() {
        if at + i >= f.len() || f[at + i] != word[i] {
            return false;
        }
        i += 1;
    }
    true
}

const fn table() -> [(u8, [u8; 7]); GLYPHS] {
    let mut t = [(0, [0; 7]); GLYPHS];
    let mut i = 0;
    while i < GLYPHS {
        let (_, c, rows) = parse(FONT, Some(i));
        t[i] = (c, rows);
        i += 1;
    }
    t
}

/// The seven rows of `c`, top first; bit 4 of each row is the leftmost pixel. Lower-case
/// letters are their capitals; a character the font lacks is drawn as `?`.
pub fn glyph(c: char) -> [u8; 7] {
    let c = c.to_ascii_uppercase();
    let find = |c: char| {
        TABLE
            .iter()
            .find(|(g, _)| char::from(*g) == c)
            .map(|(_, r)| *r)
    };
    find(c).or_else(|| find('?')).unwrap_or([0; 7])
}

/// Width in pixels of `s` drawn at `scale` (no trailing spacing).
pub fn text_width(s: &str, scale: u32) -> u32 {
    let n = s.chars().count() as u32;
    if n == 0 {
        0
    } else {
        (n * ADVANCE - 1) * scale
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn glyphs_fit_and_differ() {
        let chars: Vec<char> = "0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZ.,-+:()[]/%=_<>*'!^|#"
            .chars()
            .collect();
        for c in &chars {
            assert!(glyph(*c).iter().all(|r| *r < 32), "{c}");
            assert!(glyph(*c).iter().any(|r| *r != 0), "{c} is blank");
        }
        // Distinct bitmaps for distinct characters.
        for (i, a) in chars.iter().enumerate() {
            for b in &chars[i + 1..] {
                assert_ne!(glyph(*a), glyph(*b), "{a} and {b}");
            }
        }
        assert_eq!(glyph('a'), glyph('A'));
        assert_eq!(glyph(' '), [0; 7]);
        assert_eq!(
            glyph('~'),
            glyph('?'),
            "a missing character is drawn as `?`"
        );
        assert_eq!(glyph('0'), [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E]);
        assert_eq!(GLYPHS, 59);
        assert_eq!(text_width("AB", 2), 22);
        assert_eq!(text_width("", 1), 0);
    }
}
