//! Eigenvalue clusters of a state matrix near the imaginary axis, resolved
//! in double-double arithmetic.
//!
//! A cluster of m nearly equal eigenvalues is computed in binary64 with
//! errors of order (ε·‖A‖^m)^{1/m}: two eigenvalues 1e-7 apart at ‖A‖ = 100
//! come out as a complex pair where the matrix has a real pair, or with the
//! wrong sign of their real parts — the count of unstable poles then is
//! wrong. The stored matrix decides the question exactly; double-double
//! arithmetic (unit roundoff 2⁻¹⁰⁴) resolves it down to separations of
//! about √(2⁻¹⁰⁴)·‖A‖ ≈ 1e-16·‖A‖.
//!
//! Method: the local factor q(z) = det(zI − A)/Π_{j ∉ cluster}(z − λⱼ) is a
//! polynomial of degree m up to the (tiny, smooth) error of the other
//! eigenvalues. It is sampled at M points on a circle around the cluster,
//! det(zI − A) in double-double ([`super::dd::shifted_determinant`]), its
//! coefficients come from the discrete Fourier transform of the samples, and
//! their roots are the refined cluster. Members that stay within the
//! double-double resolution of each other are one multiple eigenvalue
//! (replaced by their centroid).

use nalgebra::DMatrix;
use num_complex::Complex64;

use super::dd::shifted_determinant;

/// Largest state dimension refined (each sample is an O(n³) double-double
/// elimination: about 1.5 ms at n = 48).
pub(crate) const MAX_REFINED_ORDER: usize = 48;
/// Largest cluster refined.
pub const MAX_CLUSTER: usize = 6;

/// Outcome of [`refine_clusters_near_axis`].
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ClusterRefinement {
    /// The eigenvalues, refined clusters replaced (conjugate pairs exact).
    pub eigenvalues: Vec<Complex64>,
    /// Clusters refined in double-double arithmetic.
    pub refined: usize,
    /// Clusters near the axis left as computed in binary64 (matrix or
    /// cluster too large, or the local fit inconsistent).
    pub unresolved: usize,
}

/// Euclidean norm of the entries without overflow.
fn frobenius(a: &DMatrix<f64>) -> f64 {
    let big = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    if big == 0.0 || !big.is_finite() {
        return big;
    }
    big * a.iter().map(|x| (x / big) * (x / big)).sum::<f64>().sqrt()
}

/// Eigenvalues of `a` (`ev`, computed in binary64) with every cluster whose
/// members' real parts are not resolved — a group of eigenvalues within
/// √(8nε)·‖A‖_F of each other whose disk meets the imaginary axis —
/// recomputed from the matrix in double-double arithmetic.
pub(crate) fn refine_clusters_near_axis(a: &DMatrix<f64>, ev: &[Complex64]) -> ClusterRefinement {
    let n = a.nrows();
    let mut out = ClusterRefinement {
        eigenvalues: ev.to_vec(),
        refined: 0,
        unresolved: 0,
    };
    let norm = frobenius(a);
    if n < 2 || ev.len() != n || norm == 0.0 || !norm.is_finite() {
        return out;
    }
    // Radius within which binary64 cannot separate two eigenvalues.
    let rho = (8.0 * n as f64 * f64::EPSILON).sqrt() * norm;
    let row_major: Vec<f64> = (0..n * n).map(|k| a[(k / n, k % n)]).collect();
    for members in clusters(ev, rho) {
        if super::interrupt::requested() {
            break;
        }
        // One of each conjugate pair of clusters: the upper one (or a
        // cluster centred on the real axis).
        let c = centre(ev, &members);
        let extent = members
            .iter()
            .map(|&i| (ev[i] - c).norm())
            .fold(0.0f64, f64::max);
        if c.im < -(extent + rho) || c.re.abs() > extent + rho {
            continue;
        }
        if n > MAX_REFINED_ORDER || members.len() > MAX_CLUSTER {
            out.unresolved += 1;
            continue;
        }
        let on_real_axis = c.im.abs() <= extent + rho;
        let c = if on_real_axis {
            Complex64::new(c.re, 0.0)
        } else {
            c
        };
        let radius = 2.0 * extent.max(rho);
        let others: Vec<Complex64> = (0..n)
            .filter(|i| !members.contains(i))
            .map(|i| ev[i])
            .collect();
        let fit = |c: Complex64, radius: f64| {
            local_roots(
                &row_major,
                n,
                c,
                radius,
                &others,
                members.len(),
                on_real_axis,
            )
        };
        match refine_cluster(fit, c, radius, dd_resolution(norm, n), on_real_axis) {
            Some(roots) => {
                let roots = merge_unresolved(roots, norm, n);
                for (&i, r) in members.iter().zip(&roots) {
                    out.eigenvalues[i] = *r;
                }
                if !on_real_axis {
                    mirror(&mut out.eigenvalues, ev, &members, &roots);
                }
                out.refined += 1;
            }
            None => out.unresolved += 1,
        }
    }
    out
}

/// Groups of eigenvalues linked by distances ≤ 2ρ (single linkage), with
/// two or more members.
fn clusters(ev: &[Complex64], rho: f64) -> Vec<Vec<usize>> {
    let label = super::components::components(ev.len(), |i, j| (ev[i] - ev[j]).norm() <= 2.0 * rho);
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for (i, &g) in label.iter().enumerate() {
        if g == groups.len() {
            groups.push(Vec::new());
        }
        groups[g].push(i);
    }
    groups.retain(|g| g.len() >= 2);
    groups
}

fn centre(ev: &[Complex64], members: &[usize]) -> Complex64 {
    members.iter().map(|&i| ev[i]).sum::<Complex64>() / members.len() as f64
}

/// Roots of the local factor of det(zI − A) in the disk |z − c| < radius,
/// or `None` if the samples are not those of a degree-m polynomial there.
fn local_roots(
    a: &[f64],
    n: usize,
    c: Complex64,
    radius: f64,
    others: &[Complex64],
    m: usize,
    real: bool,
) -> Option<Vec<Complex64>> {
    let points = 4 * m + 4;
    let mut samples = Vec::with_capacity(points);
    for k in 0..points {
        // Offset from the centre; a small rotation keeps the points off the
        // real axis, where a real eigenvalue could sit exactly.
        let th = std::f64::consts::TAU * (k as f64 + 0.25) / points as f64;
        let delta = Complex64::from_polar(radius, th);
        let (det, e) = shifted_determinant(a, n, c, delta)?;
        let z = c + delta;
        let mut v = det;
        let mut exp = e;
        for &l in others {
            v = super::complex_div(v, z - l);
            let s = v.re.abs().max(v.im.abs());
            if s != 0.0 && !(1e-100..=1e100).contains(&s) {
                let k = s.log2().round() as i32;
                v *= 2f64.powi(-k);
                exp += k;
            }
        }
        samples.push((v, exp));
    }
    let top = samples.iter().map(|s| s.1).max()?;
    let q: Vec<Complex64> = samples
        .iter()
        .map(|(v, e)| v * 2f64.powi((e - top).max(-1000)))
        .collect();
    // Coefficients of q(c + radius·w) = Σ b_d w^d: b_d = mean_k q_k·e^{−i d θ_k}.
    let coef: Vec<Complex64> = (0..points)
        .map(|d| {
            let s: Complex64 = q
                .iter()
                .enumerate()
                .map(|(k, v)| {
                    let th = std::f64::consts::TAU * (k as f64 + 0.25) / points as f64;
                    v * Complex64::from_polar(1.0, -(d as f64) * th)
                })
                .sum();
            s / points as f64
        })
        .collect();
    let lead = coef[m].norm();
    let scale = coef.iter().map(|b| b.norm()).fold(0.0f64, f64::max);
    // A monic-like degree-m factor: b_m dominates the higher coefficients
    // (which only carry the other eigenvalues' error and rounding).
    if lead.is_nan() || lead <= 0.0 || coef[m + 1..].iter().any(|b| b.norm() > 1e-6 * scale) {
        return None;
    }
    let mut b: Vec<Complex64> = coef[..=m].iter().map(|x| x / coef[m]).collect();
    if real {
        for x in b.iter_mut() {
            x.im = 0.0;
        }
    }
    let w = monic_roots(&b)?;
    if w.iter().any(|x| x.norm() >= 1.0) {
        return None;
    }
    let mut roots: Vec<Complex64> = w.iter().map(|x| c + x * radius).collect();
    if real {
        pair_conjugates(&mut roots);
    }
    Some(roots)
}

/// Separation below which double-double cannot tell eigenvalues apart:
/// √(8n·2⁻¹⁰⁴)·‖A‖_F.
fn dd_resolution(norm: f64, n: usize) -> f64 {
    (8.0 * n as f64 * 2f64.powi(-104)).sqrt() * norm
}

/// The cluster's roots from `fit` on a circle of `radius` around `c`, then
/// on circles shrunk to twice the roots' spread (at most four times, not
/// below 4× the double-double resolution): the samples carry binary64
/// rounding, so a root's accuracy is about √ε times the circle's radius
/// until the circle is of the cluster's size. Real parts within the
/// resolution of 0 are 0 (on the axis, as far as the data decide).
fn refine_cluster(
    fit: impl Fn(Complex64, f64) -> Option<Vec<Complex64>>,
    c: Complex64,
    radius: f64,
    resolution: f64,
    real: bool,
) -> Option<Vec<Complex64>> {
    let mut roots = fit(c, radius)?;
    let mut radius = radius;
    for _ in 0..4 {
        let mut c2 = roots.iter().sum::<Complex64>() / roots.len() as f64;
        if real {
            c2.im = 0.0;
        }
        let spread = roots.iter().map(|r| (r - c2).norm()).fold(0.0f64, f64::max);
        let r2 = (2.0 * spread).max(4.0 * resolution);
        if r2 >= 0.5 * radius {
            break;
        }
        match fit(c2, r2) {
            Some(r) => {
                roots = r;
                radius = r2;
            }
            None => break,
        }
    }
    for r in roots.iter_mut() {
        if r.re.abs() <= resolution {
            r.re = 0.0;
        }
    }
    Some(roots)
}

/// Roots of the monic polynomial Σ b_d w^d (b_m = 1), m ≤ [`MAX_CLUSTER`],
/// by the Durand–Kerner iteration (at most 500 sweeps).
fn monic_roots(b: &[Complex64]) -> Option<Vec<Complex64>> {
    let m = b.len() - 1;
    let eval = |w: Complex64| {
        b.iter()
            .rev()
            .fold(Complex64::new(0.0, 0.0), |acc, c| acc * w + c)
    };
    let mut w: Vec<Complex64> = (0..m)
        .map(|k| Complex64::from_polar(0.5, std::f64::consts::TAU * k as f64 / m as f64 + 0.4))
        .collect();
    for _ in 0..500 {
        let mut moved = 0.0f64;
        for i in 0..m {
            let mut d = Complex64::new(1.0, 0.0);
            for j in 0..m {
                if j != i {
                    d *= w[i] - w[j];
                }
            }
            if d.norm() == 0.0 {
                d = Complex64::new(1e-300, 0.0);
            }
            let step = eval(w[i]) / d;
            w[i] -= step;
            moved = moved.max(step.norm());
        }
        if moved <= 1e-15 {
            return Some(w);
        }
    }
    w.iter().all(|x| x.is_finite()).then_some(w)
}

/// Real-axis cluster: roots with |Im| at rounding level made real, the
/// others made exact conjugate pairs.
fn pair_conjugates(r: &mut [Complex64]) {
    let size = r.iter().map(|z| z.norm()).fold(0.0f64, f64::max);
    for z in r.iter_mut() {
        if z.im.abs() <= 1e-12 * size {
            z.im = 0.0;
        }
    }
    super::polyroots::enforce_conjugates(r);
}

/// Members within the double-double resolution of each other are one
/// multiple eigenvalue: replaced by their centroid.
fn merge_unresolved(mut roots: Vec<Complex64>, norm: f64, n: usize) -> Vec<Complex64> {
    let rho_dd = dd_resolution(norm, n);
    let spread = roots
        .iter()
        .flat_map(|a| roots.iter().map(move |b| (a - b).norm()))
        .fold(0.0f64, f64::max);
    if spread <= 2.0 * rho_dd {
        let c = roots.iter().sum::<Complex64>() / roots.len() as f64;
        for r in roots.iter_mut() {
            *r = c;
        }
    }
    roots
}

/// The conjugates of a refined upper-half-plane cluster replace the
/// members of its mirror image (the cluster of conjugates in `ev`).
fn mirror(out: &mut [Complex64], ev: &[Complex64], members: &[usize], roots: &[Complex64]) {
    let mut used = vec![false; ev.len()];
    for &i in members {
        used[i] = true;
    }
    for (&i, r) in members.iter().zip(roots) {
        let target = ev[i].conj();
        let j = (0..ev.len())
            .filter(|&j| !used[j])
            .min_by(|&x, &y| (ev[x] - target).norm().total_cmp(&(ev[y] - target).norm()));
        if let Some(j) = j {
            used[j] = true;
            out[j] = r.conj();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Companion matrix of (s² − δ²)(s + 1) = s³ + s² − δ²s − δ² with
    /// δ = 2⁻²⁷: every entry exact, eigenvalues exactly ±δ and −1. In
    /// binary64 the pair ±δ is below √(ε‖A‖) and comes out wrong.
    #[test]
    fn a_real_pair_below_binary64_resolution_is_recovered() {
        let d = 2f64.powi(-27);
        let a = DMatrix::from_row_slice(3, 3, &[-1.0, d * d, d * d, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        let raw = crate::numerics::eigen::eigenvalues(a.clone(), "test").unwrap();
        let r = refine_clusters_near_axis(&a, &raw);
        let mut ev = r.eigenvalues.clone();
        ev.sort_by(|x, y| x.re.total_cmp(&y.re));
        assert_eq!(r.refined, 1, "raw {raw:?}");
        assert!((ev[0].re + 1.0).abs() < 1e-15, "{ev:?}");
        for (got, want) in [(ev[1], -d), (ev[2], d)] {
            assert_eq!(got.im, 0.0, "{ev:?}");
            assert!(
                (got.re - want).abs() < 1e-10 * d,
                "{got} vs {want} (raw {raw:?})"
            );
        }
    }

    /// A double integrator's double eigenvalue at 0 stays one double root
    /// (the members do not separate in double-double either).
    #[test]
    fn an_exact_double_root_stays_double() {
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let r = refine_clusters_near_axis(&a, &[Complex64::new(0.0, 0.0); 2]);
        assert_eq!(r.eigenvalues[0], r.eigenvalues[1]);
        assert!(r.eigenvalues[0].norm() < 1e-20, "{:?}", r.eigenvalues);
    }

    /// (s² + 2ζs + 1)² with ζ = 1e-9 in companion form: 2 + 4ζ² rounds to
    /// 2, so the stored matrix is the companion of (s² + 1)(s² + 4ζs + 1):
    /// one pair exactly on the axis, one at −2ζ ± j√(1 − 4ζ²) — binary64
    /// gives two pairs near −ζ ± j. The upper cluster is refined, the lower
    /// mirrored: conjugates stay exact.
    #[test]
    fn conjugate_clusters_are_resolved_and_stay_conjugate() {
        let z = 1e-9;
        let c = [4.0 * z, 2.0 + 4.0 * z * z, 4.0 * z, 1.0];
        assert_eq!(c[1], 2.0);
        let a = DMatrix::from_row_slice(
            4,
            4,
            &[
                -c[0], -c[1], -c[2], -c[3], 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
                0.0,
            ],
        );
        let raw = crate::numerics::eigen::eigenvalues(a.clone(), "test").unwrap();
        let r = refine_clusters_near_axis(&a, &raw);
        let mut ev = r.eigenvalues.clone();
        ev.sort_by(|x, y| x.re.total_cmp(&y.re).then(x.im.total_cmp(&y.im)));
        let w = (1.0 - 4.0 * z * z).sqrt();
        let want = [
            Complex64::new(-2.0 * z, -w),
            Complex64::new(-2.0 * z, w),
            Complex64::new(0.0, -1.0),
            Complex64::new(0.0, 1.0),
        ];
        for (got, want) in ev.iter().zip(&want) {
            assert!((got - want).norm() < 1e-15, "{ev:?} (raw {raw:?})");
        }
        assert_eq!(ev[2].re, 0.0, "on the axis: {ev:?}");
        assert_eq!(ev[0], ev[1].conj());
        assert_eq!(ev[2], ev[3].conj());
    }
}
