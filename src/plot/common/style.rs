//! Greyscale-safe styles: a palette ordered by luminance and a dash pattern
//! or marker per series.

use super::*;

/// Data colours ordered by luminance, dark to light (Okabe–Ito, which also
/// survives colour blindness); each gets a different dash pattern.
pub(super) const PALETTE: [(u8, u8, u8); 7] = [
    (0x11, 0x11, 0x11), // near-black (pure black is plotters' axis colour)
    (0x00, 0x72, 0xB2), // blue
    (0xD5, 0x5E, 0x00), // vermilion
    (0x00, 0x9E, 0x73), // bluish green
    (0xCC, 0x79, 0xA7), // reddish purple
    (0x56, 0xB4, 0xE9), // sky blue
    (0xE6, 0x9F, 0x00), // orange
];
/// Dash patterns, px (none = solid).
pub(super) const DASHES: [Option<&str>; 6] = [
    None,
    Some("9 4"),
    Some("2 3"),
    Some("10 3 2 3"),
    Some("5 5"),
    Some("14 4 2 4 2 4"),
];

/// A line or marker style.
#[derive(Debug, Clone, PartialEq)]
pub struct Style {
    /// Stroke or fill colour.
    pub colour: RGBColor,
    /// SVG dash pattern (`stroke-dasharray`); `None` for solid.
    pub dash: Option<String>,
    /// Stroke width, px.
    pub width: u32,
}

/// Hands out unique colours: palette entry k with the k-th dash pattern,
/// greys for reference lines; a colour already used is nudged by one unit
/// so that every series stays identifiable in the SVG.
#[derive(Debug, Default)]
pub struct Styles {
    pub(super) used: Vec<(u8, u8, u8)>,
    pub(super) next: usize,
}

impl Styles {
    /// `c`, or the first unused colour after it in blue, then green
    /// (2¹⁶ candidates at most: a figure never holds that many series, and
    /// past them the colour is reused rather than searched for ever).
    pub(super) fn unique(&mut self, c: (u8, u8, u8)) -> RGBColor {
        let pick = (0..=u16::MAX)
            .map(|k| {
                let [hi, lo] = k.to_be_bytes();
                (c.0, c.1.wrapping_add(hi), c.2.wrapping_add(lo))
            })
            .find(|x| !self.used.contains(x))
            .unwrap_or(c);
        self.used.push(pick);
        RGBColor(pick.0, pick.1, pick.2)
    }

    /// The next data style: colours darkest first, each with its own dash.
    pub fn data(&mut self) -> Style {
        let k = self.next;
        self.next += 1;
        Style {
            colour: self.unique(PALETTE[k % PALETTE.len()]),
            dash: DASHES[k % DASHES.len()].map(str::to_string),
            width: 2,
        }
    }

    /// A thin grey reference line (guides, unit circle, bandwidths).
    pub fn reference(&mut self, level: u8, dash: Option<&str>) -> Style {
        Style {
            colour: self.unique((level, level, level)),
            dash: dash.map(str::to_string),
            width: 1,
        }
    }

    /// A specific colour (e.g. a marker in a series' colour family).
    pub fn fixed(&mut self, rgb: (u8, u8, u8), dash: Option<&str>, width: u32) -> Style {
        Style {
            colour: self.unique(rgb),
            dash: dash.map(str::to_string),
            width,
        }
    }
}
