//! What every figure shares: the figure type, the greyscale-safe styles,
//! clipping to the view window, and the one plotters renderer all figure
//! kinds go through.
//!
//! Rendering: each figure is described as [`Panel`]s of [`Series`] in data
//! coordinates; [`render`] clips every series to its panel's window (in
//! log₁₀ coordinates on a log axis), drops non-finite points (a gap, never a
//! `NaN` in the SVG), draws it with plotters' SVG backend (no fonts needed:
//! text is left to the viewer, laid out with plotters' built-in estimate)
//! and records per series how many points and polylines it drew.
//!
//! Greyscale: every series has its own colour from a palette ordered by
//! luminance (dark first) *and* its own dash pattern or marker shape, so a
//! figure stays readable printed in black and white. Dash patterns are SVG
//! `stroke-dasharray` attributes added after rendering (plotters' SVG
//! backend has none); series are told apart in the SVG by their unique
//! colour, which is what the tests count.

use std::fmt::Write as _;

use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use serde::Serialize;

use crate::error::{Error, Result};

mod figure;
mod geometry;
mod render;
mod style;

pub use figure::*;
pub use geometry::*;
pub use render::*;
pub use style::*;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_splits_at_the_window_and_at_gaps() {
        let x = Axis::linear("x", [0.0, 10.0]);
        let y = Axis::linear("y", [0.0, 1.0]);
        let pts = vec![
            (1.0, 0.5),
            (2.0, 0.5),
            (3.0, 5.0), // leaves
            (4.0, 0.5), // re-enters
            (5.0, f64::NAN),
            (6.0, 0.2),
            (7.0, 0.3),
        ];
        let (pieces, bad) = clip_polyline(&pts, &x, &y);
        assert_eq!(bad, 1);
        assert_eq!(pieces.len(), 3);
        for pc in &pieces {
            for &(a, b) in pc {
                assert!((0.0..=10.0).contains(&a) && (0.0..=1.0 + 1e-12).contains(&b));
            }
        }
    }

    #[test]
    fn clip_on_log_axis_uses_log_coordinates() {
        let x = Axis::log("w", [0.1, 100.0]);
        let y = Axis::linear("y", [-10.0, 10.0]);
        let pts = vec![(0.01, 0.0), (1.0, 0.0), (1000.0, 0.0)];
        let (pieces, _) = clip_polyline(&pts, &x, &y);
        assert_eq!(pieces.len(), 1);
        let p = &pieces[0];
        assert!((p[0].0 - 0.1).abs() < 1e-9 && (p[p.len() - 1].0 - 100.0).abs() < 1e-6);
    }

    #[test]
    fn polygon_clipped_to_window() {
        let x = Axis::linear("x", [0.0, 1.0]);
        let y = Axis::linear("y", [0.0, 1.0]);
        let sq = vec![(-1.0, -1.0), (2.0, -1.0), (2.0, 2.0), (-1.0, 2.0)];
        let (poly, _) = clip_polygon(&sq, &x, &y);
        assert_eq!(poly.len(), 4);
    }

    #[test]
    fn styles_are_unique() {
        let mut s = Styles::default();
        let mut seen = Vec::new();
        for _ in 0..20 {
            let c = s.data().colour;
            assert!(!seen.contains(&c));
            seen.push(c);
        }
    }

    #[test]
    fn numbers_are_compact() {
        assert_eq!(num(2.0048), "2.005");
        assert_eq!(num(40.0), "40");
        assert_eq!(num(0.25), "0.25");
        assert_eq!(log_tick(0.1), "0.1");
        assert_eq!(log_tick(1000.0), "1000");
    }
}
