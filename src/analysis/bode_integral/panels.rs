//! Panel by panel where the one rule is not accepted: Romberg on 8-interval
//! grid panels with halving, then adaptive Gauss–Kronrod; and [0, ω_first].

use super::*;

/// ω·ln|S(jω)| on [0, ω_first]; where L overflows (an integrator loop far
/// below 1e-280 rad/s) its limit 0: |ω·ln|S|| ≤ ω·(m·|ln ω| + |ln c|) is
/// below 1e-270 there.
#[inline]
pub(super) fn low_integrand(h: f64, w: f64) -> f64 {
    if h.is_finite() || w > 1e-280 {
        h * w
    } else {
        0.0
    }
}

/// Panels of [0, ω_first] in u = ln(ω_first/ω): the integrand decays like
/// e^{−u}, so wider panels further down (beyond u = 40 it is below 1e-17 of
/// its size at ω_first).
pub(super) const LOW_PANELS: [f64; 6] = [0.0, 3.0, 8.0, 14.0, 24.0, 40.0];

/// ∫₀^{ω_first} ln|S| dω with ω = ω_first·e^{−u} (`w_first` in rad/s): the
/// (integrable) logarithmic singularity of an integrator loop becomes an
/// exponentially small tail. Each of the [`LOW_PANELS`] is first tried as
/// one G7–K15 with its 15 frequencies evaluated together; a panel that fails
/// the tolerance test (the same test as the adaptive routine's first step)
/// goes to the adaptive routine.
pub(super) fn low_band(l: &OpenLoop, w_first: f64, scale: f64, acc: &mut Areas) {
    let h = |w: f64| ln_sensitivity(l, w);
    for (pair, exp_u) in LOW_PANELS.windows(2).zip(low_panel_exponentials()) {
        let mut low = |_u: &[f64; 15], out: &mut [f64; 15]| {
            let mut w = [0.0; 15];
            for (wi, &e) in w.iter_mut().zip(exp_u) {
                *wi = w_first * e;
            }
            let mut v = [Complex64::new(0.0, 0.0); 15];
            l.response_into(&w, &mut v);
            ln_sensitivity_into(&v, out);
            for (o, &wi) in out.iter_mut().zip(&w) {
                *o = low_integrand(*o, wi);
            }
        };
        let (value, err) = kronrod15_batch(&mut low, pair[0], pair[1]);
        let abs_tol = 1e-12 * scale;
        if value.is_finite() && err.abs() <= abs_tol.max(1e-10 * value.abs()) {
            acc.add(QuadratureResult {
                value,
                error: err.abs(),
                evaluations: 15,
            });
            continue;
        }
        let f = |u: f64| {
            let w = w_first * (-u).exp();
            low_integrand(h(w), w)
        };
        acc.evaluations += 15;
        let budget = acc.budget();
        acc.add(gauss_kronrod_bounded(
            f, pair[0], pair[1], abs_tol, 1e-10, 30, budget,
        ));
    }
}

/// e^{−u} at the 15 Kronrod nodes of each of the [`LOW_PANELS`]: the panels
/// are fixed, so these are computed once.
fn low_panel_exponentials() -> &'static [[f64; 15]; LOW_PANELS.len() - 1] {
    static LOW_EXP: std::sync::OnceLock<[[f64; 15]; LOW_PANELS.len() - 1]> =
        std::sync::OnceLock::new();
    LOW_EXP.get_or_init(|| {
        let mut t = [[0.0; 15]; LOW_PANELS.len() - 1];
        for (row, pair) in t.iter_mut().zip(LOW_PANELS.windows(2)) {
            for (e, u) in row.iter_mut().zip(kronrod15_nodes(pair[0], pair[1])) {
                *e = (-u).exp();
            }
        }
        t
    })
}

/// Intervals per grid panel: 8, for Romberg's table up to R(3,3).
pub(super) const PANEL: usize = 8;
/// A grid panel is accepted when its error estimate is below this × scale.
pub(super) const PANEL_TOL: f64 = 1e-9;
/// Halvings of a grid panel's spacing before it is handed to Gauss–Kronrod.
pub(super) const MAX_LEVEL: usize = 2;

/// Running totals of the numerical part.
#[derive(Default)]
pub(super) struct Areas {
    pub(super) positive: f64,
    pub(super) negative: f64,
    pub(super) error: f64,
    pub(super) evaluations: usize,
}

impl Areas {
    /// Evaluations left of [`MAX_EVALS`] for the whole integral (a cap per
    /// call would let 65 536 pieces take 65 536 caps).
    pub(super) fn budget(&self) -> usize {
        MAX_EVALS.saturating_sub(self.evaluations)
    }

    pub(super) fn add(&mut self, q: QuadratureResult) {
        self.evaluations += q.evaluations;
        self.error += q.error;
        if q.value >= 0.0 {
            self.positive += q.value;
        } else {
            self.negative += q.value;
        }
    }

    /// An accepted grid panel (values `f` at nodes `step` apart in t = ln ω,
    /// integral `q`): a panel of one sign goes to its area whole; across a
    /// sign change the positive part is that of the interpolating
    /// polynomials of its blocks of 9 nodes (whose error is of the order of
    /// the rule's), the negative part the rest, so that the two areas still
    /// add up to the value.
    pub(super) fn add_panel(&mut self, f: &[f64], step: f64, q: QuadratureResult) {
        self.error += q.error;
        if f.iter().all(|&v| v >= 0.0) {
            self.positive += q.value;
        } else if f.iter().all(|&v| v <= 0.0) {
            self.negative += q.value;
        } else {
            let p: f64 = (0..f.len() / PANEL)
                .map(|b| positive_part(&f[b * PANEL..=(b + 1) * PANEL]) * step)
                .sum();
            self.positive += p;
            self.negative += q.value - p;
        }
    }
}

/// Number of intervals from the start of `w` over which the grid is
/// uniform in ln ω (ratio constant to 1e-12: the rule's weights then hold
/// to that accuracy); 0 if the first two intervals already differ.
pub(super) fn uniform_prefix(w: &[f64]) -> usize {
    if w.len() < 3 {
        return w.len().saturating_sub(1);
    }
    let ratio = w[1] / w[0];
    let mut k = 1;
    while k + 1 < w.len() && (w[k + 1] - w[k] * ratio).abs() <= 1e-12 * w[k + 1] {
        k += 1;
    }
    k
}

/// The interpolating polynomial of 9 values at nodes 0, 1, …, 8 in Newton
/// form (forward differences Δᵏf₀): p(x) = f₀ + x(Δf₀ + (x−1)/2·(Δ²f₀ + …)).
pub(super) struct Newton9(pub(super) [f64; PANEL + 1]);

impl Newton9 {
    pub(super) fn new(f: &[f64]) -> Self {
        let mut d = [0.0; PANEL + 1];
        d.copy_from_slice(&f[..=PANEL]);
        for k in 1..=PANEL {
            for j in (k..=PANEL).rev() {
                d[j] -= d[j - 1];
            }
        }
        Newton9(d)
    }

    #[inline]
    pub(super) fn at(&self, x: f64) -> f64 {
        let mut p = self.0[PANEL];
        for k in (1..=PANEL).rev() {
            p = self.0[k - 1] + (x - (k - 1) as f64) * NEWTON_INV[k] * p;
        }
        p
    }

    /// p(x) and p'(x), by the same recurrence differentiated.
    #[inline]
    pub(super) fn with_derivative(&self, x: f64) -> (f64, f64) {
        let (mut p, mut dp) = (self.0[PANEL], 0.0);
        for k in (1..=PANEL).rev() {
            let c = NEWTON_INV[k];
            dp = c * p + (x - (k - 1) as f64) * c * dp;
            p = self.0[k - 1] + (x - (k - 1) as f64) * c * p;
        }
        (p, dp)
    }

    /// The root of p in [a, b] (p(a) = fa and p(b) = fb of opposite signs,
    /// the node values): Newton's method from the chord's root, a bisection
    /// step whenever it would leave the shrinking bracket, until a step is
    /// below 1e-9.
    pub(super) fn root_between(&self, a: f64, b: f64, fa: f64, fb: f64) -> f64 {
        let (mut lo, mut hi) = (a, b);
        let mut x = if fa != fb {
            a + fa / (fa - fb) * (b - a)
        } else {
            0.5 * (a + b)
        };
        for _ in 0..60 {
            let (v, d) = self.with_derivative(x);
            if v == 0.0 {
                return x;
            }
            if (v > 0.0) == (fa > 0.0) {
                lo = x;
            } else {
                hi = x;
            }
            let mut next = x - v / d;
            if !(next > lo.min(hi) && next < lo.max(hi)) {
                next = 0.5 * (lo + hi);
            }
            if (next - x).abs() <= 1e-9 {
                return next;
            }
            x = next;
        }
        x
    }
}

/// 1/k for the Newton form's recurrence.
pub(super) const NEWTON_INV: [f64; PANEL + 1] = [
    0.0,
    1.0,
    1.0 / 2.0,
    1.0 / 3.0,
    1.0 / 4.0,
    1.0 / 5.0,
    1.0 / 6.0,
    1.0 / 7.0,
    1.0 / 8.0,
];

/// The polynomial through the 9 values `f` at nodes 0..8, at x ∈ [0, 8].
pub(super) fn interpolate(f: &[f64], x: f64) -> f64 {
    Newton9::new(f).at(x)
}

/// ∫₀⁸ max(p, 0) dx for the interpolating polynomial p of 9 values: p's
/// roots are located between nodes of opposite sign (safeguarded Newton,
/// until a step moves the root by less than 1e-9 of a node spacing: p
/// vanishes at the root, so an error δ there changes the area only by
/// ~½|p'|δ²), and p is integrated exactly (5-point Gauss–Legendre,
/// degree 9) on the pieces between them where it is positive.
pub(super) fn positive_part(f: &[f64]) -> f64 {
    const X: [f64; 5] = [
        -0.906_179_845_938_664,
        -0.538_469_310_105_683,
        0.0,
        0.538_469_310_105_683,
        0.906_179_845_938_664,
    ];
    const W: [f64; 5] = [
        0.236_926_885_056_189,
        0.478_628_670_499_366,
        0.568_888_888_888_889,
        0.478_628_670_499_366,
        0.236_926_885_056_189,
    ];
    let poly = Newton9::new(f);
    let p = |x: f64| poly.at(x);
    let gauss = |a: f64, b: f64| {
        let (c, r) = (0.5 * (a + b), 0.5 * (b - a));
        r * X
            .iter()
            .zip(&W)
            .map(|(&x, &w)| w * p(c + r * x))
            .sum::<f64>()
    };
    // The roots between nodes of opposite sign split [0, 8] into pieces,
    // each holding at least one node; a piece whose nodes are all ≤ 0 adds
    // nothing, the others their (non-negative) integral.
    let mut total = 0.0;
    let mut start = 0.0;
    let mut first_node = 0;
    let mut piece = |a: f64, b: f64, nodes: &[f64]| {
        if nodes.iter().any(|&v| v > 0.0) {
            total += gauss(a, b).max(0.0);
        }
    };
    for j in 0..PANEL {
        if (f[j] > 0.0 && f[j + 1] < 0.0) || (f[j] < 0.0 && f[j + 1] > 0.0) {
            let x = poly.root_between(j as f64, j as f64 + 1.0, f[j], f[j + 1]);
            piece(start, x, &f[first_node..=j]);
            start = x;
            first_node = j + 1;
        }
    }
    piece(start, PANEL as f64, &f[first_node..=PANEL]);
    total
}

/// ∫ ln|S| over [scan_w[0], scan_w[last]] by adaptive Gauss–Kronrod on
/// pieces of at most a factor of 2 in ω (and half a delay period), split at
/// the sign changes of ln|S| between the scan nodes (`scan_h` = ln|S| there;
/// polished by Brent's method in ln ω) and at `splits`. Each piece to
/// 1e-11·scale absolute or 1e-10 relative.
pub(super) fn integrate_gk<H: Fn(f64) -> f64>(
    h: &H,
    scan_w: &[f64],
    scan_h: &[f64],
    splits: &[f64],
    max_width: f64,
    scale: f64,
    acc: &mut Areas,
) {
    let (a, b) = (scan_w[0], scan_w[scan_w.len() - 1]);
    let max_width = max_width.max((b - a) / MAX_GK_PIECES);
    let mut breaks: Vec<f64> = Vec::new();
    let mut w = a;
    // Doubling from a > 0 or steps of max_width: bounded by both counts
    // (a start at 0 steps by max_width first).
    for _ in 0..MAX_GK_PIECES as usize + 2 * f64::MAX_EXP as usize {
        if w.partial_cmp(&b) != Some(std::cmp::Ordering::Less) {
            break;
        }
        breaks.push(w);
        let next = (2.0 * w).min(w + max_width);
        w = if next > w {
            next
        } else {
            w + max_width.max(b - w)
        };
    }
    for k in 0..scan_w.len() - 1 {
        let (ha, hb) = (scan_h[k], scan_h[k + 1]);
        if ha.is_finite() && hb.is_finite() && ha.signum() != hb.signum() && ha != 0.0 && hb != 0.0
        {
            let mut evals = 0;
            let root = brent_root(
                |x| {
                    evals += 1;
                    h(x.exp())
                },
                scan_w[k].ln(),
                scan_w[k + 1].ln(),
                1e-13,
            );
            acc.evaluations += evals;
            if let Some(x) = root {
                breaks.push(x.exp());
            }
        }
    }
    breaks.extend(splits.iter().copied().filter(|&w| w > a && w < b));
    breaks.push(b);
    breaks.sort_by(f64::total_cmp);
    breaks.dedup_by(|x, y| (*x - *y).abs() <= 1e-14 * y.abs());
    for (i, pair) in breaks.windows(2).enumerate() {
        if i % 64 == 63 && interrupt::requested() {
            break;
        }
        let budget = acc.budget();
        acc.add(gauss_kronrod_bounded(
            h,
            pair[0],
            pair[1],
            1e-11 * scale,
            1e-10,
            50,
            budget,
        ));
    }
}

/// The grid part panel by panel (`f_grid` = ω·ln|S| at the lattice nodes,
/// `step` apart in ln ω): Romberg with halving ([`romberg_panel`]), and a
/// panel still failing by adaptive Gauss–Kronrod on its finest nodes.
pub(super) fn grid_panels(part: &Integrand, f_grid: &[f64], step: f64, acc: &mut Areas) {
    let lat = part.lat;
    let h = |w: f64| part.h(w);
    // Buffers reused across panels (the loop is allocation-free once they
    // have grown to the finest level used).
    let mut panel = PanelNodes::default();
    for p0 in (0..part.grid_end).step_by(PANEL) {
        if interrupt::requested() {
            break;
        }
        panel.load(lat, f_grid, p0, &part.splits);
        if !romberg_panel(part, &mut panel, step, acc) {
            let h_nodes: Vec<f64> = panel.l.iter().map(|&v| ln_sensitivity_of(v)).collect();
            integrate_gk(
                &h,
                &panel.w,
                &h_nodes,
                &panel.inside,
                part.max_width,
                part.scale,
                acc,
            );
        }
    }
}

/// One grid panel's nodes at the current level of halving, and scratch
/// space for the next.
#[derive(Default)]
pub(super) struct PanelNodes {
    /// Split frequencies strictly inside the panel, rad/s.
    inside: Vec<f64>,
    /// Frequencies (rad/s), L and ω·ln|S| at the nodes.
    w: Vec<f64>,
    l: Vec<Complex64>,
    f: Vec<f64>,
    /// The next level's nodes, built here and swapped in.
    w2: Vec<f64>,
    l2: Vec<Complex64>,
    f2: Vec<f64>,
    /// Geometric midpoints and L there.
    mids: Vec<f64>,
    l_mids: Vec<Complex64>,
}

impl PanelNodes {
    /// The panel of lattice nodes `p0..=p0 + PANEL`.
    fn load(&mut self, lat: &GridResponse, f_grid: &[f64], p0: usize, splits: &[f64]) {
        let (wa, wb) = (lat.w[p0], lat.w[p0 + PANEL]);
        self.inside.clear();
        self.inside
            .extend(splits.iter().copied().filter(|&w| w > wa && w < wb));
        self.w.clear();
        self.w.extend_from_slice(&lat.w[p0..=p0 + PANEL]);
        self.l.clear();
        self.l.extend_from_slice(&lat.l[p0..=p0 + PANEL]);
        self.f.clear();
        self.f.extend_from_slice(&f_grid[p0..=p0 + PANEL]);
    }

    /// Halves the spacing: L at the geometric midpoints (uniform in t),
    /// evaluated together.
    fn halve(&mut self, l: &OpenLoop, acc: &mut Areas) {
        self.mids.clear();
        self.mids
            .extend(self.w.windows(2).map(|p| (p[0] * p[1]).sqrt()));
        self.l_mids.clear();
        self.l_mids
            .resize(self.mids.len(), Complex64::new(0.0, 0.0));
        l.response_into(&self.mids, &mut self.l_mids);
        acc.evaluations += self.mids.len();
        let n = self.w.len();
        self.w2.clear();
        self.l2.clear();
        self.f2.clear();
        for k in 0..n {
            self.w2.push(self.w[k]);
            self.l2.push(self.l[k]);
            self.f2.push(self.f[k]);
            if k + 1 < n {
                self.w2.push(self.mids[k]);
                self.l2.push(self.l_mids[k]);
                self.f2
                    .push(ln_sensitivity_of(self.l_mids[k]) * self.mids[k]);
            }
        }
        std::mem::swap(&mut self.w, &mut self.w2);
        std::mem::swap(&mut self.l, &mut self.l2);
        std::mem::swap(&mut self.f, &mut self.f2);
    }
}

/// Integrates one panel by Romberg (`step` its lattice spacing in ln ω),
/// halving the spacing up to [`MAX_LEVEL`] times until the estimate is below
/// [`PANEL_TOL`]·scale and the nodes see every split frequency inside; adds
/// the accepted value to `acc` and says whether there was one.
fn romberg_panel(part: &Integrand, panel: &mut PanelNodes, step: f64, acc: &mut Areas) -> bool {
    let scale = part.scale;
    let wa = panel.w[0];
    let mut h_step = step;
    for level in 0..=MAX_LEVEL {
        let accepted = romberg(&panel.f, h_step).filter(|q| {
            q.error <= PANEL_TOL * scale
                && sees_splits(part, &panel.f, wa, h_step, &panel.inside, acc)
        });
        if let Some(q) = accepted {
            acc.add_panel(&panel.f, h_step, q);
            return true;
        }
        if level == MAX_LEVEL {
            break;
        }
        panel.halve(part.l, acc);
        h_step *= 0.5;
    }
    false
}

/// Whether a feature the peak search found (e.g. a narrow resonance) at each
/// of the split frequencies `inside` (rad/s) is visible to the panel's nodes
/// (values `f` from `wa` rad/s, `h_step` apart in ln ω): their interpolant
/// must match the integrand there. Each check costs an evaluation.
fn sees_splits(
    part: &Integrand,
    f: &[f64],
    wa: f64,
    h_step: f64,
    inside: &[f64],
    acc: &mut Areas,
) -> bool {
    inside.iter().all(|&ws| {
        let x = (ws / wa).ln() / h_step;
        let block = ((x / PANEL as f64) as usize).min(f.len() / PANEL - 1);
        let fb = &f[block * PANEL..=(block + 1) * PANEL];
        let xb = x - (block * PANEL) as f64;
        let miss = (interpolate(fb, xb) - part.h(ws) * ws).abs() * (f.len() - 1) as f64 * h_step;
        acc.evaluations += 1;
        miss <= PANEL_TOL * part.scale
    })
}

/// Most points of the scan that extends the grid to the end of the numeric
/// part (20 per decade over the whole f64 range).
const MAX_SCAN_EXTENSION: usize = 20 * 640;

/// Above the grid's log-uniform part (or the whole range for a grid that
/// has none) up to the end of the numerical part: adaptive Gauss–Kronrod,
/// the nodes of the sign scan being the grid points in range extended by 20
/// per decade.
pub(super) fn above_grid(part: &Integrand, acc: &mut Areas) {
    let (g, num_end, n_scan) = (part.g, part.num_end, part.n_scan);
    let h = |w: f64| part.h(w);
    let w_rest = part.lat.w[part.grid_end].min(num_end);
    if w_rest >= num_end {
        return;
    }
    let k0 = g.w.partition_point(|&w| w < w_rest).min(n_scan);
    let mut w_scan: Vec<f64> = g.w[k0..n_scan].to_vec();
    let mut h_scan: Vec<f64> = part.h_grid[k0..n_scan].to_vec();
    if w_scan.first() != Some(&w_rest) {
        w_scan.insert(0, w_rest);
        h_scan.insert(0, h(w_rest));
    }
    let mut w_ext = w_scan.last().copied().unwrap_or(w_rest);
    // 20 points per decade from a positive start: at most 20 per decade of
    // the f64 range (the cap only guards a start at 0).
    for _ in 0..MAX_SCAN_EXTENSION {
        if w_ext.partial_cmp(&num_end) != Some(std::cmp::Ordering::Less) {
            break;
        }
        w_ext = (w_ext.max(f64::MIN_POSITIVE) * 10f64.powf(0.05)).min(num_end);
        w_scan.push(w_ext);
        h_scan.push(h(w_ext));
    }
    let rest_splits: Vec<f64> = part
        .splits
        .iter()
        .copied()
        .filter(|&w| w > w_rest && w < num_end)
        .collect();
    integrate_gk(
        &h,
        &w_scan,
        &h_scan,
        &rest_splits,
        part.max_width,
        part.scale,
        acc,
    );
}
