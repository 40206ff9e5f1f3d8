//! Text as pixels, in an 8×8 bitmap font (`font8x8`): the labels of plumb's PNG charts and the
//! operator's lamp in Rerun, without font files or system libraries.

use font8x8::UnicodeFonts;

/// The pixels of `s` set in the font at `scale`× (8·scale px a character), as offsets from the
/// text's top-left corner: `(x right, y down)`. Characters the font lacks are left blank.
pub fn pixels(s: &str, scale: i64) -> impl Iterator<Item = (i64, i64)> + '_ {
    s.chars().enumerate().flat_map(move |(k, ch)| {
        let glyph = font8x8::BASIC_FONTS
            .get(ch)
            .or_else(|| font8x8::LATIN_FONTS.get(ch))
            .or_else(|| font8x8::GREEK_FONTS.get(ch))
            .unwrap_or([0; 8]);
        let off = k as i64 * 8 * scale;
        (0..8usize).flat_map(move |row| {
            (0..8i64).filter(move |col| glyph[row] & (1 << col) != 0).flat_map(move |col| {
                (0..scale)
                    .flat_map(move |sy| (0..scale).map(move |sx| (off + col * scale + sx, row as i64 * scale + sy)))
            })
        })
    })
}

/// Width of `s` at `scale`, px.
pub fn width(s: &str, scale: i64) -> i64 {
    s.chars().count() as i64 * 8 * scale
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_glyph_sets_pixels_inside_its_cell() {
        let px: Vec<_> = super::pixels("I°", 2).collect();
        assert!(!px.is_empty());
        assert!(px.iter().all(|&(x, y)| (0..32).contains(&x) && (0..16).contains(&y)));
        assert!(px.iter().any(|&(x, _)| x >= 16), "the degree sign is drawn");
        assert_eq!(super::width("I°", 2), 32);
    }
}
