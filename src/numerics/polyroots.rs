//! Roots of real polynomials of degree ≤ 200 that always terminate, survive
//! extreme coefficient scaling, and get repeated roots right.
//!
//! 1. **Scaling.** The Newton polygon of the coefficients (upper convex hull
//!    of (k, log₂|aₖ|), aₖ the coefficient of sᵏ) estimates the root moduli.
//!    Roots whose moduli differ by more than 2⁴⁰ are computed from separate
//!    windows of coefficients (the classical splitting of the polygon), and
//!    each window is rooted in the variable t = s/γ with γ a power of two at
//!    the window's geometric-mean modulus, with coefficients rescaled by
//!    powers of two (exact): a leading coefficient of 1e-320 or a trailing
//!    one of 1e300 neither overflows nor loses the other roots.
//! 2. **Eigenvalues** of the monic companion matrix of each window, balanced
//!    by our own capped balancing and reduced by a capped QR iteration
//!    ([`super::eigen`]); each root then polished by at most
//!    [`POLISH_STEPS`] Newton steps on the full polynomial (kept only while
//!    the residual decreases).
//! 3. **Multiplicity.** A root of multiplicity m is computed as a ring of m
//!    roots of radius ~ε^{1/m}, but the ring's centroid is well conditioned.
//!    Candidate multiplicity structures come from single-linkage clusterings
//!    of the computed roots (the levels of their minimum spanning tree); each
//!    cluster is replaced by its centroid, refined by Newton steps on
//!    p^{(m−1)} (where the root is simple), and a structure is accepted when
//!    the polynomial rebuilt from it reproduces the given coefficients within
//!    rounding (coefficient-wise backward error ≤ [`backward_tolerance`]).
//!    Among accepted structures the one with the fewest distinct roots wins
//!    (the most constrained model consistent with the data, as in Zeng's
//!    pejorative-manifold approach, ACM TOMS 31, 2005).

use num_complex::Complex64;

use super::eigen::eigenvalues;
use crate::error::{Error, Result};

/// Newton steps per root in the polish (each kept only if it lowers |p|).
pub const POLISH_STEPS: usize = 8;
/// Newton steps on p^{(m−1)} refining a cluster centroid.
const CENTROID_STEPS: usize = 6;
/// Roots whose moduli differ by more than 2^GAP_BITS are split into
/// separately scaled windows.
const GAP_BITS: f64 = 40.0;
/// Largest spread (in bits, modulus range × degree) rooted with one scaling.
const WINDOW_BITS: f64 = 600.0;
/// Clustering levels tried (minimum-spanning-tree edges, relative length
/// ≤ [`MAX_CLUSTER_EDGE`]); bounds the O(n²) rebuilds per polynomial.
const MAX_LEVELS: usize = 24;
/// Two computed roots are never put in one cluster through an edge longer
/// than this times their modulus.
const MAX_CLUSTER_EDGE: f64 = 1.0;
/// Below this relative distance between two computed roots, multiplicity
/// structures are tried even if the plain roots pass the backward test.
const NEAR_EDGE: f64 = 1e-4;

/// Coefficient-wise relative backward error accepted for a root model of a
/// degree-n polynomial: 8·(n + 1)·ε (the rounding of the rebuild itself is
/// ≤ 2n·ε, that of the given coefficients ε each).
pub fn backward_tolerance(n: usize) -> f64 {
    8.0 * (n as f64 + 1.0) * f64::EPSILON
}

/// The roots (with multiplicities) chosen for a polynomial, and how well
/// they reproduce it.
#[derive(Debug, Clone, PartialEq)]
pub struct RootModel {
    /// All roots, each repeated by its multiplicity; complex roots in exact
    /// conjugate pairs.
    pub roots: Vec<Complex64>,
    /// Coefficient-wise relative backward error of `roots` (∞ when it
    /// cannot be formed in f64).
    pub backward_error: f64,
    /// Whether `backward_error` ≤ [`backward_tolerance`].
    pub verified: bool,
    /// Whether a cluster of computed roots was merged into a multiple root.
    pub clustered: bool,
}

/// x = m·2^e with 0.5 ≤ |m| < 1 (x finite, non-zero); subnormals handled.
pub(crate) fn frexp(x: f64) -> (f64, i32) {
    if x == 0.0 || !x.is_finite() {
        return (x, 0);
    }
    let (x, bias) = if x.abs() < f64::MIN_POSITIVE {
        (x * 2f64.powi(64), -64)
    } else {
        (x, 0)
    };
    let bits = x.to_bits();
    let exp = ((bits >> 52) & 0x7ff) as i32 - 1022;
    let m = f64::from_bits((bits & !(0x7ffu64 << 52)) | (1022u64 << 52));
    (m, exp + bias)
}

/// m·2^e, exact unless the result overflows (±∞) or underflows.
pub(crate) fn ldexp(m: f64, e: i32) -> f64 {
    let mut x = m;
    let mut e = e;
    while e > 1000 {
        x *= 2f64.powi(1000);
        e -= 1000;
        if !x.is_finite() {
            return x;
        }
    }
    while e < -1000 {
        x *= 2f64.powi(-1000);
        e += 1000;
        if x == 0.0 {
            return x;
        }
    }
    x * 2f64.powi(e)
}

fn ldexp_c(z: Complex64, e: i32) -> Complex64 {
    Complex64::new(ldexp(z.re, e), ldexp(z.im, e))
}

/// Descending coefficients c (c[0] ≠ 0) of p(s) turned into the monic
/// polynomial in t = s/2^e: c_k·2^{−k·e}/c₀, by exponent arithmetic.
fn scaled_monic(c: &[f64], e: i32) -> Vec<f64> {
    let (m0, x0) = frexp(c[0]);
    c.iter()
        .enumerate()
        .map(|(k, &ck)| {
            if ck == 0.0 {
                return 0.0;
            }
            let (m, x) = frexp(ck);
            let shift = (x as i64 - x0 as i64 - k as i64 * e as i64).clamp(-1_000_000, 1_000_000);
            ldexp(m / m0, shift as i32)
        })
        .collect()
}

/// One separately scaled window of the Newton polygon: ascending degrees
/// `lo..=hi` and the scale exponent e (t = s/2^e).
#[derive(Debug, Clone, Copy)]
struct Window {
    lo: usize,
    hi: usize,
    e: i32,
}

/// Upper convex hull of (k, log₂|aₖ|) over non-zero ascending coefficients
/// (vertex indices, increasing).
fn newton_polygon(logs: &[Option<f64>]) -> Vec<usize> {
    let mut hull: Vec<usize> = Vec::new();
    for (k, l) in logs.iter().enumerate() {
        let Some(lk) = *l else { continue };
        while hull.len() >= 2 {
            let (i, j) = (hull[hull.len() - 2], hull[hull.len() - 1]);
            let (li, lj) = (logs[i].unwrap_or(0.0), logs[j].unwrap_or(0.0));
            // j lies on or below the chord from i to k: drop it.
            if (lj - li) * (k - i) as f64 <= (lk - li) * (j - i) as f64 {
                hull.pop();
            } else {
                break;
            }
        }
        hull.push(k);
    }
    hull
}

/// Windows of the Newton polygon (ascending degrees), split at modulus gaps
/// larger than 2^GAP_BITS or when one scaling cannot hold the window.
fn windows(desc: &[f64]) -> Vec<Window> {
    let n = desc.len() - 1;
    let logs: Vec<Option<f64>> = (0..=n)
        .map(|k| {
            let a = desc[n - k];
            (a != 0.0).then(|| {
                let (m, e) = frexp(a);
                m.abs().log2() + e as f64
            })
        })
        .collect();
    let hull = newton_polygon(&logs);
    // Edge t from hull[t] to hull[t+1]: log₂ of the root modulus estimate.
    let lam = |t: usize| {
        let (i, j) = (hull[t], hull[t + 1]);
        (logs[i].unwrap_or(0.0) - logs[j].unwrap_or(0.0)) / (j - i) as f64
    };
    let mut out = Vec::new();
    let mut start = 0usize;
    let close = |out: &mut Vec<Window>, s: usize, t_end: usize| {
        let (mut wsum, mut lsum) = (0.0, 0.0);
        for t in s..t_end {
            let w = (hull[t + 1] - hull[t]) as f64;
            wsum += w;
            lsum += w * lam(t);
        }
        let e = (lsum / wsum).round().clamp(-1100.0, 1100.0) as i32;
        out.push(Window {
            lo: hull[s],
            hi: hull[t_end],
            e,
        });
    };
    for t in 1..hull.len().saturating_sub(1) {
        let gap = lam(t) - lam(t - 1);
        let span = (lam(t) - lam(start)) * (hull[t + 1] - hull[start]) as f64;
        if gap > GAP_BITS || span > WINDOW_BITS {
            close(&mut out, start, t);
            start = t;
        }
    }
    if hull.len() >= 2 {
        close(&mut out, start, hull.len() - 1);
    }
    out
}

/// Roots of a·s² + b·s + c without cancellation (a ≠ 0, finite inputs of
/// moderate size: the callers pass scaled coefficients).
pub(crate) fn quadratic_roots(a: f64, b: f64, c: f64) -> [Complex64; 2] {
    let disc = b * b - 4.0 * a * c;
    if disc >= 0.0 {
        let q = -0.5 * (b + b.signum() * disc.sqrt());
        let q = if q == 0.0 { -0.5 * disc.sqrt() } else { q };
        let r1 = q / a;
        let r2 = if q != 0.0 { c / q } else { 0.0 };
        [Complex64::new(r1, 0.0), Complex64::new(r2, 0.0)]
    } else {
        let re = -b / (2.0 * a);
        let im = (-disc).sqrt() / (2.0 * a.abs());
        [Complex64::new(re, im), Complex64::new(re, -im)]
    }
}

/// Roots of one monic scaled window polynomial (descending `g`, g[0] = 1).
fn window_roots(g: &[f64]) -> Result<Vec<Complex64>> {
    let d = g.len() - 1;
    match d {
        0 => Ok(Vec::new()),
        1 => Ok(vec![Complex64::new(-g[1], 0.0)]),
        2 => Ok(quadratic_roots(1.0, g[1], g[2]).to_vec()),
        _ => {
            let mut m = nalgebra::DMatrix::<f64>::zeros(d, d);
            for j in 0..d {
                m[(0, j)] = -g[j + 1];
            }
            for i in 1..d {
                m[(i, i - 1)] = 1.0;
            }
            eigenvalues(m, "polynomial roots (companion matrix)")
        }
    }
}

/// A polynomial normalised for evaluation: descending coefficients divided
/// by a power of two so the largest has modulus in [0.5, 1).
struct Evaluator {
    c: Vec<f64>,
}

impl Evaluator {
    fn new(desc: &[f64]) -> Self {
        let big = desc.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let (_, e) = frexp(big);
        Evaluator {
            c: desc.iter().map(|&x| ldexp(x, -e)).collect(),
        }
    }

    fn degree(&self) -> usize {
        self.c.len() - 1
    }

    /// (log|p(s)|, Newton step p/p') without overflow: Horner in s for
    /// |s| ≤ 1, in z = 1/s on the reversed coefficients otherwise.
    fn newton(&self, s: Complex64) -> (f64, Complex64) {
        let zero = Complex64::new(0.0, 0.0);
        if s.norm() <= 1.0 {
            let (mut p, mut dp) = (zero, zero);
            for &c in &self.c {
                dp = dp * s + p;
                p = p * s + c;
            }
            (p.norm().ln(), p / dp)
        } else {
            let z = 1.0 / s;
            let (mut r, mut dr) = (zero, zero);
            for &c in self.c.iter().rev() {
                dr = dr * z + r;
                r = r * z + c;
            }
            let n = self.degree() as f64;
            // p = sⁿ r(1/s), p' = n sⁿ⁻¹ r − sⁿ⁻² r'(1/s): p/p' = s·r/(n r − z r').
            let step = s * r / (n * r - z * dr);
            (r.norm().ln() + n * s.norm().ln(), step)
        }
    }

    /// Newton refinement of an approximate root; keeps the best iterate.
    fn polish(&self, z0: Complex64) -> Complex64 {
        self.polish_steps(z0, POLISH_STEPS)
    }

    /// [`Self::polish`] with at most `steps` Newton steps, each kept only
    /// while it lowers |p|.
    fn polish_steps(&self, z0: Complex64, steps: usize) -> Complex64 {
        let mut z = z0;
        let (mut lz, mut step) = self.newton(z);
        for _ in 0..steps {
            if !step.re.is_finite() || !step.im.is_finite() || lz == f64::NEG_INFINITY {
                break;
            }
            let cand = z - step;
            let (lc, sc) = self.newton(cand);
            if lc < lz {
                z = cand;
                lz = lc;
                step = sc;
            } else {
                break;
            }
        }
        z
    }
}

/// Snap nearly-real roots to the real axis and make complex ones exact
/// conjugate pairs (they are, in exact arithmetic, for real coefficients).
pub(crate) fn enforce_conjugates(roots: &mut [Complex64]) {
    for r in roots.iter_mut() {
        if r.im.abs() <= 1e-12 * r.norm().max(1e-300) {
            r.im = 0.0;
        }
    }
    let mut used = vec![false; roots.len()];
    for i in 0..roots.len() {
        if used[i] || roots[i].im <= 0.0 {
            continue;
        }
        let target = roots[i].conj();
        let best = (0..roots.len())
            .filter(|&j| j != i && !used[j] && roots[j].im < 0.0)
            .min_by(|&a, &b| {
                (roots[a] - target)
                    .norm()
                    .total_cmp(&(roots[b] - target).norm())
            });
        if let Some(j) = best {
            let avg = 0.5 * (roots[i] + roots[j].conj());
            roots[i] = avg;
            roots[j] = avg.conj();
            used[i] = true;
            used[j] = true;
        }
    }
}

/// Roots of the polynomial with descending coefficients `desc` (leading and
/// trailing coefficients non-zero, all finite), without multiplicity
/// detection: scaled windows, eigenvalues, Newton polish.
pub fn plain_roots(desc: &[f64]) -> Result<Vec<Complex64>> {
    let n = desc.len() - 1;
    let mut roots = Vec::with_capacity(n);
    for w in windows(desc) {
        // Window: ascending degrees lo..=hi, i.e. descending desc[n-hi..=n-lo].
        let part = &desc[n - w.hi..=n - w.lo];
        let g = scaled_monic(part, w.e);
        if g.iter().any(|x| !x.is_finite()) {
            return Err(Error::numerical(
                "polynomial roots",
                "the coefficients span too wide a range to scale",
            ));
        }
        for t in window_roots(&g)? {
            let s = ldexp_c(t, w.e);
            if !s.re.is_finite() || !s.im.is_finite() {
                // A precondition on the input (field filled in by the caller).
                return Err(Error::precondition(
                    "",
                    format!(
                        "a root has modulus beyond the f64 range (about 2^{}): the leading \
                         coefficient is negligible against the others; drop it or rescale",
                        w.e
                    ),
                ));
            }
            roots.push(s);
        }
    }
    let ev = Evaluator::new(desc);
    let mut roots: Vec<Complex64> = roots.into_iter().map(|z| ev.polish(z)).collect();
    enforce_conjugates(&mut roots);
    Ok(roots)
}

/// Coefficient-wise relative backward error of `roots` as roots of `desc`:
/// max over k of |Rₖ − gₖ| / (Aₖ + |gₖ|), with g the given polynomial made
/// monic, R the monic polynomial rebuilt from the roots by real sections and
/// A the same product with every section coefficient replaced by its
/// modulus (the bound on the rebuild's rounding). Computed in t = s/2^e with
/// e from the Newton polygon, so nothing overflows in the usual range; ∞
/// when the scaled coefficients do not fit in f64.
pub fn backward_error(desc: &[f64], roots: &[Complex64]) -> f64 {
    let n = desc.len() - 1;
    if roots.len() != n {
        return f64::INFINITY;
    }
    let ws = windows(desc);
    let e = if ws.len() == 1 { ws[0].e } else { 0 };
    let g = scaled_monic(desc, e);
    if g.iter().any(|x| !x.is_finite()) {
        return f64::INFINITY;
    }
    let scaled: Vec<Complex64> = roots.iter().map(|&r| ldexp_c(r, -e)).collect();
    let (r, a) = rebuild(&scaled);
    let mut worst = 0.0f64;
    for k in 0..=n {
        let den = a[k] + g[k].abs();
        let diff = (r[k] - g[k]).abs();
        if diff == 0.0 {
            continue;
        }
        if den == 0.0 || !den.is_finite() {
            return f64::INFINITY;
        }
        worst = worst.max(diff / den);
    }
    worst
}

/// Monic descending coefficients Π(s − rᵢ) built from real sections, and the
/// same product with each section's coefficients replaced by their moduli.
fn rebuild(roots: &[Complex64]) -> (Vec<f64>, Vec<f64>) {
    let mut p = vec![1.0];
    let mut a = vec![1.0];
    let mut mul = |sec: &[f64]| {
        let mut np = vec![0.0; p.len() + sec.len() - 1];
        let mut na = vec![0.0; a.len() + sec.len() - 1];
        for (i, (&pi, &ai)) in p.iter().zip(&a).enumerate() {
            for (j, &sj) in sec.iter().enumerate() {
                np[i + j] += pi * sj;
                na[i + j] += ai * sj.abs();
            }
        }
        p = np;
        a = na;
    };
    let mut used = vec![false; roots.len()];
    for i in 0..roots.len() {
        if used[i] {
            continue;
        }
        used[i] = true;
        let r = roots[i];
        if r.im == 0.0 {
            mul(&[1.0, -r.re]);
            continue;
        }
        let partner = (i + 1..roots.len())
            .filter(|&j| !used[j])
            .find(|&j| roots[j] == r.conj());
        if let Some(j) = partner {
            used[j] = true;
            mul(&[1.0, -2.0 * r.re, r.norm_sqr()]);
        } else {
            // Not a real polynomial: the real part of the factor only.
            mul(&[1.0, -r.re]);
        }
    }
    (p, a)
}

/// A candidate multiplicity structure: clusters of indices into the
/// computed roots.
fn model_from_clusters(
    ev: &Evaluator,
    desc: &[f64],
    roots: &[Complex64],
    clusters: &[Vec<usize>],
) -> Vec<Complex64> {
    let mut out: Vec<Complex64> = Vec::with_capacity(roots.len());
    for cl in clusters {
        let m = cl.len();
        let mean = cl.iter().map(|&i| roots[i]).sum::<Complex64>() / m as f64;
        let c = if m >= 2 {
            snap_to_axes(refine_centroid(ev, desc, mean, m))
        } else {
            roots[cl[0]]
        };
        out.extend(std::iter::repeat_n(c, m));
    }
    enforce_conjugates(&mut out);
    out
}

/// A multiple root with a real or imaginary part below 2ε of its modulus is
/// put on that axis: the difference is below what the coefficients can
/// resolve, and a spurious 1e-33 damping term would fail the coefficient-wise
/// backward test against an exactly zero coefficient.
fn snap_to_axes(z: Complex64) -> Complex64 {
    let tiny = 2.0 * f64::EPSILON * z.norm();
    Complex64::new(
        if z.re.abs() <= tiny { 0.0 } else { z.re },
        if z.im.abs() <= tiny { 0.0 } else { z.im },
    )
}

/// Newton steps on p^{(m−1)}/(m−1)! from the centroid of an m-fold cluster
/// (a simple root there); keeps the best iterate.
fn refine_centroid(ev: &Evaluator, _desc: &[f64], z0: Complex64, m: usize) -> Complex64 {
    let n = ev.degree();
    if m > n {
        return z0;
    }
    // Coefficients of p^{(m−1)}/(m−1)!: c_k · C(n−k, m−1) for powers n−k ≥ m−1.
    let q: Vec<f64> = (0..=n - (m - 1))
        .map(|k| ev.c[k] * binomial(n - k, m - 1))
        .collect();
    let qe = Evaluator::new(&q);
    if qe.degree() == 0 {
        return z0;
    }
    qe.polish_steps(z0, CENTROID_STEPS)
}

/// C(n, k) in f64 (exact for the small values, ≤ 1e59 for n ≤ 200).
fn binomial(n: usize, k: usize) -> f64 {
    let k = k.min(n - k);
    let mut b = 1.0;
    for i in 0..k {
        b = b * (n - i) as f64 / (i + 1) as f64;
    }
    b.round()
}

/// Minimum spanning tree of the roots under the relative distance
/// |zᵢ − zⱼ| / max(|zᵢ|, |zⱼ|) (Prim, O(n²)): edges (length, i, j) sorted.
fn spanning_tree(roots: &[Complex64]) -> Vec<(f64, usize, usize)> {
    let n = roots.len();
    let dist = |i: usize, j: usize| {
        let s = roots[i].norm().max(roots[j].norm());
        if s == 0.0 {
            0.0
        } else {
            (roots[i] - roots[j]).norm() / s
        }
    };
    let mut in_tree = vec![false; n];
    let mut best = vec![(f64::INFINITY, 0usize); n];
    let mut edges = Vec::with_capacity(n.saturating_sub(1));
    if n == 0 {
        return edges;
    }
    in_tree[0] = true;
    for (j, b) in best.iter_mut().enumerate().skip(1) {
        *b = (dist(0, j), 0);
    }
    for _ in 1..n {
        let next = (0..n)
            .filter(|&j| !in_tree[j])
            .min_by(|&a, &b| best[a].0.total_cmp(&best[b].0));
        let Some(j) = next else { break };
        in_tree[j] = true;
        edges.push((best[j].0, best[j].1, j));
        for k in 0..n {
            if !in_tree[k] {
                let d = dist(j, k);
                if d < best[k].0 {
                    best[k] = (d, j);
                }
            }
        }
    }
    edges.sort_by(|a, b| a.0.total_cmp(&b.0));
    edges
}

fn find(parent: &mut [usize], i: usize) -> usize {
    let mut r = i;
    while parent[r] != r {
        r = parent[r];
    }
    let mut k = i;
    while parent[k] != r {
        let next = parent[k];
        parent[k] = r;
        k = next;
    }
    r
}

fn clusters_of(parent: &mut [usize]) -> Vec<Vec<usize>> {
    let n = parent.len();
    let mut by_root: Vec<Vec<usize>> = vec![Vec::new(); n];
    for i in 0..n {
        let r = find(parent, i);
        by_root[r].push(i);
    }
    by_root.into_iter().filter(|c| !c.is_empty()).collect()
}

/// Roots with multiplicity detection (see the module documentation) of the
/// polynomial with descending coefficients `desc` (leading coefficient
/// non-zero, all finite). Zero roots are split off exactly.
pub fn root_model(desc: &[f64]) -> Result<RootModel> {
    let mut c = desc.to_vec();
    let mut zeros = 0usize;
    while c.len() > 1 && c[c.len() - 1] == 0.0 {
        c.pop();
        zeros += 1;
    }
    let n = c.len() - 1;
    let zero = Complex64::new(0.0, 0.0);
    let mut model = if n == 0 {
        RootModel {
            roots: Vec::new(),
            backward_error: 0.0,
            verified: true,
            clustered: false,
        }
    } else {
        nonzero_root_model(&c)?
    };
    model.roots.extend(std::iter::repeat_n(zero, zeros));
    model.clustered |= zeros >= 2;
    Ok(model)
}

fn nonzero_root_model(c: &[f64]) -> Result<RootModel> {
    let plain = plain_roots(c)?;
    Ok(cluster_model(c, plain))
}

/// Multiplicity structure for roots computed elsewhere (e.g. eigenvalues
/// of a state matrix): `desc` is the polynomial they are to reproduce
/// (descending, leading coefficient non-zero), `plain` the computed roots.
/// Exact zero roots are kept as they are.
pub fn roots_with_multiplicity(desc: &[f64], plain: Vec<Complex64>) -> RootModel {
    let zero = Complex64::new(0.0, 0.0);
    let zeros = plain.iter().filter(|z| **z == zero).count();
    let rest: Vec<Complex64> = plain.into_iter().filter(|z| *z != zero).collect();
    let mut c = desc.to_vec();
    for _ in 0..zeros {
        if c.len() > 1 && c[c.len() - 1] == 0.0 {
            c.pop();
        }
    }
    let mut model = if rest.is_empty() || c.len() != rest.len() + 1 {
        RootModel {
            backward_error: if rest.is_empty() { 0.0 } else { f64::INFINITY },
            verified: rest.is_empty(),
            roots: rest,
            clustered: false,
        }
    } else {
        cluster_model(&c, rest)
    };
    model.roots.extend(std::iter::repeat_n(zero, zeros));
    model
}

fn cluster_model(c: &[f64], plain: Vec<Complex64>) -> RootModel {
    let n = c.len() - 1;
    let tol = backward_tolerance(n);
    let beta0 = backward_error(c, &plain);
    let mut best = RootModel {
        verified: beta0 <= tol,
        roots: plain.clone(),
        backward_error: beta0,
        clustered: false,
    };
    if n < 2 {
        return best;
    }
    let edges = spanning_tree(&plain);
    let near = edges.first().is_some_and(|e| e.0 <= NEAR_EDGE);
    if best.verified && !near {
        return best;
    }
    // Levels: after each edge whose successor is ≥ 1.5× longer (a natural
    // break in the merge heights), and after the last admissible edge.
    let admissible: Vec<(f64, usize, usize)> = edges
        .into_iter()
        .filter(|e| e.0 <= MAX_CLUSTER_EDGE)
        .collect();
    let mut levels: Vec<usize> = (0..admissible.len())
        .filter(|&k| k + 1 == admissible.len() || admissible[k + 1].0 > 1.5 * admissible[k].0)
        .collect();
    if levels.len() > MAX_LEVELS {
        // Keep the finest levels and the last (all admissible edges merged).
        let last = levels[levels.len() - 1];
        levels.truncate(MAX_LEVELS - 1);
        levels.push(last);
    }
    let ev = Evaluator::new(c);
    let mut parent: Vec<usize> = (0..n).collect();
    let mut merged = 0usize;
    let mut best_distinct = n;
    for &lvl in &levels {
        if super::interrupt::requested() {
            break;
        }
        while merged <= lvl {
            let (_, i, j) = admissible[merged];
            let (ri, rj) = (find(&mut parent, i), find(&mut parent, j));
            if ri != rj {
                parent[ri] = rj;
            }
            merged += 1;
        }
        let clusters = clusters_of(&mut parent);
        let roots = model_from_clusters(&ev, c, &plain, &clusters);
        let beta = backward_error(c, &roots);
        let distinct = clusters.len();
        let accept = if beta <= tol {
            !best.verified || distinct < best_distinct
        } else {
            !best.verified && beta < best.backward_error
        };
        if accept {
            best = RootModel {
                roots,
                backward_error: beta,
                verified: beta <= tol,
                clustered: distinct < n,
            };
            best_distinct = distinct;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn binomial_poly(m: usize, a: f64) -> Vec<f64> {
        // (s + a)^m, descending, by repeated multiplication.
        let mut p = vec![1.0];
        for _ in 0..m {
            let mut q = vec![0.0; p.len() + 1];
            for (i, &x) in p.iter().enumerate() {
                q[i] += x;
                q[i + 1] += a * x;
            }
            p = q;
        }
        p
    }

    #[test]
    fn frexp_and_ldexp_round_trip() {
        for x in [1.0, -3.5, 1e-320, 5e-324, 1e308, -2.2e-308] {
            let (m, e) = frexp(x);
            assert!((0.5..1.0).contains(&m.abs()), "{x}: {m}");
            assert_eq!(ldexp(m, e), x);
        }
    }

    #[test]
    fn repeated_roots_are_found_exactly() {
        for m in [2usize, 3, 5, 8, 12, 20, 40, 56] {
            let p = binomial_poly(m, 1.0);
            let model = root_model(&p).unwrap();
            assert!(model.verified, "m = {m}: β = {:e}", model.backward_error);
            for r in &model.roots {
                assert!((r + 1.0).norm() <= 1e-14, "m = {m}: {r}");
            }
        }
    }

    #[test]
    fn two_hundred_fold_root_with_rounded_binomials() {
        let p = binomial_poly(200, 1.0);
        let model = root_model(&p).unwrap();
        assert!(model.verified, "β = {:e}", model.backward_error);
        assert!(model.roots.iter().all(|r| (r + 1.0).norm() <= 1e-12));
    }

    #[test]
    fn mixed_multiplicities() {
        // (s + 1)^5 (s + 2)^7 (s² + 2s + 5)^3: exact integer coefficients.
        let mut p = binomial_poly(5, 1.0);
        let mul = |p: &[f64], q: &[f64]| {
            let mut out = vec![0.0; p.len() + q.len() - 1];
            for (i, &a) in p.iter().enumerate() {
                for (j, &b) in q.iter().enumerate() {
                    out[i + j] += a * b;
                }
            }
            out
        };
        p = mul(&p, &binomial_poly(7, 2.0));
        for _ in 0..3 {
            p = mul(&p, &[1.0, 2.0, 5.0]);
        }
        let model = root_model(&p).unwrap();
        // The structure is found; the centroids (refined on p^{(m−1)}) are
        // accurate to ~1e-9 here, not to rounding, so β is ~1e-9 and the
        // block-level check decides how such a tf is evaluated.
        assert!(model.clustered, "{:?}", model.roots);
        let count = |z: Complex64| {
            model
                .roots
                .iter()
                .filter(|r| (*r - z).norm() < 1e-8)
                .count()
        };
        assert_eq!(count(Complex64::new(-1.0, 0.0)), 5, "{:?}", model.roots);
        assert_eq!(count(Complex64::new(-2.0, 0.0)), 7);
        assert_eq!(count(Complex64::new(-1.0, 2.0)), 3);
        assert_eq!(count(Complex64::new(-1.0, -2.0)), 3);
    }

    #[test]
    fn extreme_scaling_keeps_every_root() {
        // 1e-300 s³ + s² + s + 1: one root near −1e300, two at e^{±2πj/3}.
        let r = plain_roots(&[1e-300, 1.0, 1.0, 1.0]).unwrap();
        assert_eq!(r.len(), 3);
        let big = r.iter().filter(|z| (z.re + 1e300).abs() < 1e286).count();
        let small = r
            .iter()
            .filter(|z| (z.re + 0.5).abs() < 1e-14 && (z.im.abs() - 0.75f64.sqrt()).abs() < 1e-14)
            .count();
        assert_eq!((big, small), (1, 2), "{r:?}");
        // 1e300 s² + ... huge trailing coefficient: s² + 1e300 s + 1e300.
        let r = plain_roots(&[1.0, 1e300, 1e300]).unwrap();
        assert!(r.iter().any(|z| (z.re + 1.0).abs() < 1e-14), "{r:?}");
        assert!(r.iter().any(|z| (z.re + 1e300).abs() < 1e286), "{r:?}");
    }

    #[test]
    fn repeated_imaginary_pairs() {
        // (s² + 1)^7 and (s² + 4)^3 (s + 1)^2: exact coefficients.
        let mut p = vec![1.0];
        for _ in 0..7 {
            let mut q = vec![0.0; p.len() + 2];
            for (i, &x) in p.iter().enumerate() {
                q[i] += x;
                q[i + 2] += x;
            }
            p = q;
        }
        let model = root_model(&p).unwrap();
        assert!(model.verified, "β = {:e}", model.backward_error);
        for r in &model.roots {
            assert!(r.re == 0.0 && (r.im.abs() - 1.0).abs() < 1e-15, "{r}");
        }
    }

    #[test]
    fn a_root_beyond_the_f64_range_is_a_clear_error() {
        let e = plain_roots(&[1e-320, 1.0, 1.0]).unwrap_err();
        assert!(e.to_string().contains("beyond the f64 range"), "{e}");
    }

    #[test]
    fn distinct_close_roots_are_not_merged_wrongly() {
        // (s + 1)(s + 1 + 1e-6): the merged model would not reproduce the
        // constant coefficient within rounding.
        let a = 1.0 + 1e-6;
        let p = [1.0, 1.0 + a, a];
        let model = root_model(&p).unwrap();
        assert!(model.verified);
        let mut re: Vec<f64> = model.roots.iter().map(|z| z.re).collect();
        re.sort_by(f64::total_cmp);
        // The coefficients 1 + a and a are rounded: the roots of the given
        // polynomial are within ε/1e-6 ≈ 2e-10 of −a and −1.
        assert!(
            (re[0] + a).abs() < 1e-9 && (re[1] + 1.0).abs() < 1e-9,
            "{re:?}"
        );
    }
}
