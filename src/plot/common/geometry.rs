//! Geometry in data coordinates: dB, log spacing, ranges and ticks, and
//! clipping of polylines, points and polygons to a panel's window.

use super::*;

/// 20 log₁₀ x.
pub fn db(x: f64) -> f64 {
    20.0 * x.log10()
}

/// `n` log-spaced frequencies on [a, b] (a, b > 0).
pub fn logspace(a: f64, b: f64, n: usize) -> Vec<f64> {
    let (la, lb) = (a.log10(), b.log10());
    let n = n.max(2);
    (0..n)
        .map(|k| 10f64.powf(la + (lb - la) * k as f64 / (n - 1) as f64))
        .collect()
}

/// `v` rounded to 7 significant digits (keeps the saved figure data small;
/// far below a pixel).
pub fn sig(v: f64) -> f64 {
    if v.is_finite() && v != 0.0 {
        format!("{v:.6e}").parse().unwrap_or(v)
    } else {
        v
    }
}

/// Powers of ten enclosing [lo, hi] (both > 0).
pub fn decades(lo: f64, hi: f64) -> [f64; 2] {
    [
        10f64.powf(lo.log10().floor()),
        10f64.powf(hi.log10().ceil()),
    ]
}

/// Finite min and max of some values.
pub fn finite_range(values: impl IntoIterator<Item = f64>) -> Option<[f64; 2]> {
    let mut r: Option<[f64; 2]> = None;
    for v in values.into_iter().filter(|v| v.is_finite()) {
        r = Some(match r {
            None => [v, v],
            Some([a, b]) => [a.min(v), b.max(v)],
        });
    }
    r
}

/// [a, b] widened by a fraction of its span (or ±1 when empty).
pub fn pad(r: [f64; 2], frac: f64) -> [f64; 2] {
    let span = r[1] - r[0];
    if span > 0.0 {
        [r[0] - frac * span, r[1] + frac * span]
    } else {
        let m = r[0].abs().max(1.0) * 0.1;
        [r[0] - m, r[1] + m]
    }
}

/// A compact number for labels (4 significant digits).
pub fn num(v: f64) -> String {
    if !v.is_finite() {
        return "n/a".into();
    }
    let a = v.abs();
    if a != 0.0 && !(1e-3..1e5).contains(&a) {
        format!("{v:.3e}")
    } else {
        let digits = if a == 0.0 {
            0
        } else {
            (3 - a.log10().floor() as i32).clamp(0, 6) as usize
        };
        let s = format!("{v:.digits$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    }
}

/// Tick label of a log axis: powers of ten as 0.01 … 1000 (1eN beyond),
/// other ticks (narrow ranges) as plain numbers.
pub(super) fn log_tick(v: f64) -> String {
    let e = v.log10();
    if (e - e.round()).abs() < 1e-6 {
        let e = e.round() as i32;
        if (-3..=4).contains(&e) {
            num(10f64.powi(e))
        } else {
            format!("1e{e}")
        }
    } else {
        num(v)
    }
}

pub(super) fn lin_tick(v: f64) -> String {
    num(if v.abs() < 1e-12 { 0.0 } else { v })
}

/// Clips a polyline to the window (Liang–Barsky per segment, in view
/// coordinates, i.e. log₁₀ on a log axis). Non-finite points end a piece.
/// Returns the pieces (each ≥ 2 points) and the number of non-finite inputs.
pub(super) fn clip_polyline(
    pts: &[(f64, f64)],
    x: &Axis,
    y: &Axis,
) -> (Vec<Vec<(f64, f64)>>, usize) {
    let (x0, x1) = (x.to_view(x.range[0]), x.to_view(x.range[1]));
    let (y0, y1) = (y.to_view(y.range[0]), y.to_view(y.range[1]));
    let mut pieces: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    let mut bad = 0;
    let mut prev: Option<(f64, f64)> = None;
    let flush = |cur: &mut Vec<(f64, f64)>, pieces: &mut Vec<Vec<(f64, f64)>>| {
        if cur.len() >= 2 {
            pieces.push(std::mem::take(cur));
        } else {
            cur.clear();
        }
    };
    for &(px, py) in pts {
        let v = (x.to_view(px), y.to_view(py));
        if !(v.0.is_finite() && v.1.is_finite()) {
            bad += 1;
            flush(&mut cur, &mut pieces);
            prev = None;
            continue;
        }
        let Some(p) = prev else {
            prev = Some(v);
            if v.0 >= x0 && v.0 <= x1 && v.1 >= y0 && v.1 <= y1 {
                cur.push(v);
            }
            continue;
        };
        prev = Some(v);
        let (dx, dy) = (v.0 - p.0, v.1 - p.1);
        let Some((t0, t1)) = liang_barsky(p, (dx, dy), [x0, x1, y0, y1]) else {
            flush(&mut cur, &mut pieces);
            continue;
        };
        let a = (p.0 + t0 * dx, p.1 + t0 * dy);
        let b = (p.0 + t1 * dx, p.1 + t1 * dy);
        if t0 > 0.0 {
            // Entering the window: a new piece.
            flush(&mut cur, &mut pieces);
            cur.push(a);
        } else if cur.is_empty() {
            cur.push(a);
        }
        cur.push(b);
        if t1 < 1.0 {
            flush(&mut cur, &mut pieces);
        }
    }
    flush(&mut cur, &mut pieces);
    let back = |pc: Vec<(f64, f64)>| {
        pc.into_iter()
            .map(|(a, b)| (x.view_to_data(a), y.view_to_data(b)))
            .collect::<Vec<_>>()
    };
    (pieces.into_iter().map(back).collect(), bad)
}

/// Liang–Barsky: the parameters [t0, t1] ⊆ [0, 1] of the part of the
/// segment from `p` by `(dx, dy)` inside the window [x0, x1] × [y0, y1]
/// (view coordinates); `None` when no part is.
fn liang_barsky(
    p: (f64, f64),
    (dx, dy): (f64, f64),
    [x0, x1, y0, y1]: [f64; 4],
) -> Option<(f64, f64)> {
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (pk, qk) in [
        (-dx, p.0 - x0),
        (dx, x1 - p.0),
        (-dy, p.1 - y0),
        (dy, y1 - p.1),
    ] {
        if pk == 0.0 {
            if qk < 0.0 {
                return None;
            }
        } else {
            let r = qk / pk;
            if pk < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
            if t0 > t1 {
                return None;
            }
        }
    }
    Some((t0, t1))
}

/// Points inside the window (markers), and the number of non-finite ones.
pub(super) fn clip_points(pts: &[(f64, f64)], x: &Axis, y: &Axis) -> (Vec<(f64, f64)>, usize) {
    let mut bad = 0;
    let inside = pts
        .iter()
        .copied()
        .filter(|&(px, py)| {
            let v = (x.to_view(px), y.to_view(py));
            if !(v.0.is_finite() && v.1.is_finite()) {
                bad += 1;
                return false;
            }
            px >= x.range[0] && px <= x.range[1] && py >= y.range[0] && py <= y.range[1]
        })
        .collect();
    (inside, bad)
}

/// Clips a polygon to the window (Sutherland–Hodgman, view coordinates).
pub(super) fn clip_polygon(pts: &[(f64, f64)], x: &Axis, y: &Axis) -> (Vec<(f64, f64)>, usize) {
    let bad = pts
        .iter()
        .filter(|&&(a, b)| !(x.to_view(a).is_finite() && y.to_view(b).is_finite()))
        .count();
    let mut poly: Vec<(f64, f64)> = pts
        .iter()
        .map(|&(a, b)| (x.to_view(a), y.to_view(b)))
        .filter(|v| v.0.is_finite() && v.1.is_finite())
        .collect();
    let (x0, x1) = (x.to_view(x.range[0]), x.to_view(x.range[1]));
    let (y0, y1) = (y.to_view(y.range[0]), y.to_view(y.range[1]));
    // (axis 0 = x, 1 = y; keep >= bound if lower else <= bound)
    for (axis, bound, lower) in [(0, x0, true), (0, x1, false), (1, y0, true), (1, y1, false)] {
        if poly.is_empty() {
            break;
        }
        let get = |p: (f64, f64)| if axis == 0 { p.0 } else { p.1 };
        let inside = |p: (f64, f64)| {
            if lower {
                get(p) >= bound
            } else {
                get(p) <= bound
            }
        };
        let mut out = Vec::with_capacity(poly.len() + 4);
        for i in 0..poly.len() {
            let cur = poly[i];
            let prv = poly[(i + poly.len() - 1) % poly.len()];
            let cross = |a: (f64, f64), b: (f64, f64)| {
                let t = (bound - get(a)) / (get(b) - get(a));
                (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1))
            };
            match (inside(prv), inside(cur)) {
                (true, true) => out.push(cur),
                (true, false) => out.push(cross(prv, cur)),
                (false, true) => {
                    out.push(cross(prv, cur));
                    out.push(cur);
                }
                (false, false) => {}
            }
        }
        poly = out;
    }
    let poly = poly
        .into_iter()
        .map(|(a, b)| (x.view_to_data(a), y.view_to_data(b)))
        .collect();
    (poly, bad)
}

pub(super) fn bounds(pts: impl IntoIterator<Item = (f64, f64)>) -> Option<[f64; 4]> {
    let mut b: Option<[f64; 4]> = None;
    for (x, y) in pts {
        b = Some(match b {
            None => [x, x, y, y],
            Some([a, c, d, e]) => [a.min(x), c.max(x), d.min(y), e.max(y)],
        });
    }
    b
}

pub(super) fn hex(c: RGBColor) -> String {
    format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)
}

pub(super) fn plot_error(e: impl std::fmt::Display) -> Error {
    Error::numerical("plot rendering", e.to_string())
}
