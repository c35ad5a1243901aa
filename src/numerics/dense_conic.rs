//! A dense primal–dual interior-point method for conic programs with few
//! variables and any number of rows,
//!
//!   minimise qᵀz  subject to  A z + s = h,  s ∈ K = R₊^l × SOC(k₁) × …,
//!
//! and its dual, maximise −hᵀy subject to Aᵀy + q = 0, y ∈ K. These are the
//! design's CCP subproblems (2–30 variables, 10–10 000 rows) and the cloud's
//! bound lines (2 variables), where a sparse solver's set-up (equilibration,
//! ordering, symbolic factorisation) costs more than the iterations.
//!
//! The method is the infeasible-start path-following method of CVXOPT's cone
//! solvers (L. Vandenberghe, "The CVXOPT linear and quadratic cone program
//! solvers", 2010, §§ 4–5): Nesterov–Todd scaling W (W y = W⁻¹ s = λ),
//! Mehrotra's predictor–corrector, and each Newton system reduced to the
//! n × n normal equations (W⁻¹A)ᵀ(W⁻¹A) Δz = r, solved by a dense Cholesky
//! factorisation with one step of iterative refinement. Rows are scaled to
//! unit norm (a cone's rows by one factor) and columns to unit largest
//! entry before the iterations.
//!
//! It certifies a solution only when the scaled residuals meet
//! [`TOL`] (primal ‖Az + s − h‖∞ ≤ TOL·max(1, ‖h‖∞), dual
//! ‖Aᵀy + q‖∞ ≤ TOL·max(1, ‖q‖∞), gap sᵀy ≤ TOL·max(1, |qᵀz|)), Clarabel's
//! default tolerances, within [`MAX_ITERATIONS`]. Otherwise — infeasible or
//! unbounded programs, which it cannot certify, or a numerical breakdown —
//! it returns `None` and the caller falls back to Clarabel.

/// Feasibility and gap tolerance (Clarabel's `tol_feas`, `tol_gap_rel`).
pub(crate) const TOL: f64 = 1e-8;

/// Iteration limit; well-posed programs here take 8–25 iterations.
pub(crate) const MAX_ITERATIONS: usize = 60;

/// Fraction of the step to the cone's boundary.
const STEP_FRACTION: f64 = 0.99;

/// Largest number of variables this dense method is used for (the normal
/// equations are n × n).
pub(crate) const MAX_VARIABLES: usize = 64;

/// One cone of the product, covering rows `start..start + dim`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Cone {
    /// `dim` nonnegative rows.
    Nonnegative { start: usize, dim: usize },
    /// One second-order cone s₀ ≥ ‖s₁‖₂ of dimension `dim` ≥ 1.
    SecondOrder { start: usize, dim: usize },
}

impl Cone {
    fn range(&self) -> std::ops::Range<usize> {
        match *self {
            Cone::Nonnegative { start, dim } | Cone::SecondOrder { start, dim } => {
                start..start + dim
            }
        }
    }
}

/// The program: `a` row-major m × n.
#[derive(Debug, Clone)]
pub(crate) struct DenseConic<'a> {
    pub n: usize,
    pub a: &'a [f64],
    pub h: &'a [f64],
    pub q: &'a [f64],
    pub cones: &'a [Cone],
}

/// Nesterov–Todd scaling of one cone at (s, y).
#[derive(Debug, Clone)]
enum Scaling {
    /// W = diag(w).
    Diagonal(Vec<f64>),
    /// W = η[v₀ v₁ᵀ; v₁ I + v₁v₁ᵀ/(1 + v₀)] with vᵀJv = 1,
    /// J = diag(1, −1, …, −1) (so W² = η²(2vvᵀ − J)).
    Soc { eta: f64, v: Vec<f64> },
}

impl Scaling {
    fn of(cone: &Cone, s: &[f64], y: &[f64]) -> Option<Scaling> {
        match cone {
            Cone::Nonnegative { .. } => {
                let w: Vec<f64> = s.iter().zip(y).map(|(s, y)| (s / y).sqrt()).collect();
                w.iter()
                    .all(|w| w.is_finite() && *w > 0.0)
                    .then_some(Scaling::Diagonal(w))
            }
            Cone::SecondOrder { .. } => {
                let sn = soc_norm(s)?;
                let yn = soc_norm(y)?;
                let dot: f64 = s.iter().zip(y).map(|(a, b)| a * b).sum::<f64>() / (sn * yn);
                let gamma = ((1.0 + dot) / 2.0).sqrt();
                let mut v: Vec<f64> = s.iter().map(|x| x / sn).collect();
                v[0] += y[0] / yn;
                for (vi, yi) in v.iter_mut().zip(y).skip(1) {
                    *vi -= yi / yn;
                }
                for vi in &mut v {
                    *vi /= 2.0 * gamma;
                }
                let eta = (sn / yn).sqrt();
                (eta.is_finite() && eta > 0.0 && v.iter().all(|x| x.is_finite()))
                    .then_some(Scaling::Soc { eta, v })
            }
        }
    }

    /// out = W x (`inverse`: W⁻¹ x).
    fn apply(&self, x: &[f64], out: &mut [f64], inverse: bool) {
        match self {
            Scaling::Diagonal(w) => {
                for ((o, x), w) in out.iter_mut().zip(x).zip(w) {
                    *o = if inverse { x / w } else { x * w };
                }
            }
            Scaling::Soc { eta, v } => {
                // W = η[v₀ v₁ᵀ; v₁ I + v₁v₁ᵀ/(1 + v₀)], W⁻¹ = J W J / η².
                let sign = if inverse { -1.0 } else { 1.0 };
                let f = if inverse { 1.0 / eta } else { *eta };
                let v1x1 = dot(&v[1..], &x[1..]);
                out[0] = f * (v[0] * x[0] + sign * v1x1);
                let c = sign * x[0] + v1x1 / (1.0 + v[0]);
                for i in 1..x.len() {
                    out[i] = f * (x[i] + c * v[i]);
                }
            }
        }
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// √(x₀² − ‖x₁‖²) for x strictly inside the cone.
fn soc_norm(x: &[f64]) -> Option<f64> {
    let t = x[1..].iter().map(|v| v * v).sum::<f64>().sqrt();
    if x[0] <= t {
        return None;
    }
    let d = ((x[0] - t) * (x[0] + t)).sqrt();
    (d.is_finite() && d > 0.0).then_some(d)
}

/// The Jordan product u ∘ v on one cone.
fn product(cone: &Cone, u: &[f64], v: &[f64], out: &mut [f64]) {
    match cone {
        Cone::Nonnegative { .. } => {
            for ((o, a), b) in out.iter_mut().zip(u).zip(v) {
                *o = a * b;
            }
        }
        Cone::SecondOrder { .. } => {
            out[0] = dot(u, v);
            for i in 1..u.len() {
                out[i] = u[0] * v[i] + v[0] * u[i];
            }
        }
    }
}

/// x with λ ∘ x = d on one cone (λ inside it).
fn divide(cone: &Cone, lambda: &[f64], d: &[f64], out: &mut [f64]) {
    match cone {
        Cone::Nonnegative { .. } => {
            for ((o, l), d) in out.iter_mut().zip(lambda).zip(d) {
                *o = d / l;
            }
        }
        Cone::SecondOrder { .. } => {
            let l0 = lambda[0];
            let l1d1 = dot(&lambda[1..], &d[1..]);
            let det = lambda[0] * lambda[0] - dot(&lambda[1..], &lambda[1..]);
            let x0 = (l0 * d[0] - l1d1) / det;
            out[0] = x0;
            for i in 1..d.len() {
                out[i] = (d[i] - x0 * lambda[i]) / l0;
            }
        }
    }
}

/// Largest α ≤ `cap` with x + α dx in the cone (x inside it).
fn max_step(cone: &Cone, x: &[f64], dx: &[f64], cap: f64) -> f64 {
    match cone {
        Cone::Nonnegative { .. } => x
            .iter()
            .zip(dx)
            .filter(|(_, d)| **d < 0.0)
            .fold(cap, |m, (x, d)| m.min(-x / d)),
        Cone::SecondOrder { .. } => {
            // (x₀ + αd₀)² − ‖x₁ + αd₁‖² = aα² + bα + c with c > 0.
            let a = dx[0] * dx[0] - dot(&dx[1..], &dx[1..]);
            let b = 2.0 * (x[0] * dx[0] - dot(&x[1..], &dx[1..]));
            let c = x[0] * x[0] - dot(&x[1..], &x[1..]);
            let mut alpha = cap;
            if dx[0] < 0.0 {
                alpha = alpha.min(-x[0] / dx[0]);
            }
            let disc = b * b - 4.0 * a * c;
            if disc >= 0.0 {
                let qq = -0.5 * (b + b.signum() * disc.sqrt());
                for root in [qq / a, c / qq] {
                    if root.is_finite() && root > 0.0 {
                        alpha = alpha.min(root);
                    }
                }
            }
            alpha
        }
    }
}

/// Dense Cholesky factor (lower, row-major n × n) of a symmetric positive
/// definite matrix, with a relative diagonal shift of 1e-13 that keeps
/// rank-deficient normal equations factorable.
fn cholesky(h: &[f64], n: usize) -> Option<Vec<f64>> {
    let scale = (0..n).map(|i| h[i * n + i]).fold(0.0f64, f64::max);
    if !(scale.is_finite() && scale > 0.0) {
        return None;
    }
    let shift = 1e-13 * scale;
    let mut l = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let mut sum = h[i * n + j];
            for k in 0..j {
                sum -= l[i * n + k] * l[j * n + k];
            }
            if i == j {
                let d = sum + shift;
                if !(d > 0.0 && d.is_finite()) {
                    return None;
                }
                l[i * n + i] = d.sqrt();
            } else {
                l[i * n + j] = sum / l[j * n + j];
            }
        }
    }
    Some(l)
}

fn cholesky_solve(l: &[f64], n: usize, b: &mut [f64]) {
    for i in 0..n {
        let mut sum = b[i];
        for k in 0..i {
            sum -= l[i * n + k] * b[k];
        }
        b[i] = sum / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut sum = b[i];
        for k in i + 1..n {
            sum -= l[k * n + i] * b[k];
        }
        b[i] = sum / l[i * n + i];
    }
}

/// The iterate and the per-iteration work arrays.
struct Iterate {
    z: Vec<f64>,
    s: Vec<f64>,
    y: Vec<f64>,
}

/// The scaled program and its factorisation at the current scaling.
struct Kkt<'p> {
    p: &'p Scaled,
    scalings: Vec<Scaling>,
    /// W⁻¹A, row-major m × n.
    wa: Vec<f64>,
    /// Cholesky factor of (W⁻¹A)ᵀ(W⁻¹A).
    l: Vec<f64>,
    hmat: Vec<f64>,
}

/// The program after row and column scaling.
struct Scaled {
    m: usize,
    n: usize,
    a: Vec<f64>,
    h: Vec<f64>,
    q: Vec<f64>,
    cones: Vec<Cone>,
    /// z = col ∘ z̃.
    col: Vec<f64>,
}

impl Scaled {
    fn new(p: &DenseConic) -> Option<Scaled> {
        let n = p.n;
        let m = p.h.len();
        if n == 0 || m == 0 || p.a.len() != m * n || p.q.len() != n {
            return None;
        }
        let mut a = p.a.to_vec();
        let mut h = p.h.to_vec();
        let row_norm = |a: &[f64], i: usize| dot(&a[i * n..(i + 1) * n], &a[i * n..(i + 1) * n]);
        for cone in p.cones {
            let r = cone.range();
            let rows: Vec<f64> = match cone {
                Cone::Nonnegative { .. } => r.clone().map(|i| row_norm(&a, i).sqrt()).collect(),
                Cone::SecondOrder { .. } => {
                    let big = r
                        .clone()
                        .map(|i| row_norm(&a, i))
                        .fold(0.0, f64::max)
                        .sqrt();
                    vec![big; r.len()]
                }
            };
            for (i, norm) in r.zip(rows) {
                let d = if norm > 0.0 && norm.is_finite() {
                    1.0 / norm
                } else {
                    1.0
                };
                for v in &mut a[i * n..(i + 1) * n] {
                    *v *= d;
                }
                h[i] *= d;
            }
        }
        let mut col = vec![1.0; n];
        for (j, c) in col.iter_mut().enumerate() {
            let big = (0..m).map(|i| a[i * n + j].abs()).fold(0.0, f64::max);
            if big > 0.0 && big.is_finite() {
                *c = 1.0 / big;
            }
        }
        for i in 0..m {
            for j in 0..n {
                a[i * n + j] *= col[j];
            }
        }
        let q: Vec<f64> = p.q.iter().zip(&col).map(|(q, c)| q * c).collect();
        let all = a.iter().chain(&h).chain(&q).all(|v| v.is_finite());
        all.then(|| Scaled {
            m,
            n,
            a,
            h,
            q,
            cones: p.cones.to_vec(),
            col,
        })
    }

    fn a_times(&self, z: &[f64], out: &mut [f64]) {
        for (i, o) in out.iter_mut().enumerate() {
            *o = dot(&self.a[i * self.n..(i + 1) * self.n], z);
        }
    }

    fn at_times(&self, y: &[f64], out: &mut [f64]) {
        out.iter_mut().for_each(|o| *o = 0.0);
        for (i, yi) in y.iter().enumerate() {
            for (o, a) in out.iter_mut().zip(&self.a[i * self.n..(i + 1) * self.n]) {
                *o += a * yi;
            }
        }
    }

    /// Degree of the cone (number of nonnegative rows plus cones).
    fn degree(&self) -> f64 {
        self.cones
            .iter()
            .map(|c| match c {
                Cone::Nonnegative { dim, .. } => *dim,
                Cone::SecondOrder { .. } => 1,
            })
            .sum::<usize>() as f64
    }

    /// x shifted into the cone's interior when it is not inside it.
    fn push_inside(&self, x: &mut [f64]) {
        let worst = self
            .cones
            .iter()
            .map(|c| {
                let v = &x[c.range()];
                match c {
                    Cone::Nonnegative { .. } => v.iter().map(|t| -t).fold(f64::MIN, f64::max),
                    Cone::SecondOrder { .. } => dot(&v[1..], &v[1..]).sqrt() - v[0],
                }
            })
            .fold(f64::MIN, f64::max);
        if worst >= -1e-8 {
            self.add_identity(x, 1.0 + worst.max(0.0));
        }
    }

    /// x += t·e (e the cone's identity).
    fn add_identity(&self, x: &mut [f64], t: f64) {
        for c in &self.cones {
            match *c {
                Cone::Nonnegative { start, dim } => {
                    x[start..start + dim].iter_mut().for_each(|v| *v += t);
                }
                Cone::SecondOrder { start, .. } => x[start] += t,
            }
        }
    }

    fn initial(&self) -> Option<Iterate> {
        let (m, n) = (self.m, self.n);
        let mut h0 = vec![0.0; n * n];
        for i in 0..m {
            let r = &self.a[i * n..(i + 1) * n];
            for j in 0..n {
                for k in 0..=j {
                    h0[j * n + k] += r[j] * r[k];
                }
            }
        }
        symmetrise(&mut h0, n);
        let l = cholesky(&h0, n)?;
        let mut z = vec![0.0; n];
        self.at_times(&self.h, &mut z);
        cholesky_solve(&l, n, &mut z);
        let mut az = vec![0.0; m];
        self.a_times(&z, &mut az);
        let mut s: Vec<f64> = self.h.iter().zip(&az).map(|(h, a)| h - a).collect();
        let mut w: Vec<f64> = self.q.iter().map(|q| -q).collect();
        cholesky_solve(&l, n, &mut w);
        let mut y = vec![0.0; m];
        self.a_times(&w, &mut y);
        self.push_inside(&mut s);
        self.push_inside(&mut y);
        Some(Iterate { z, s, y })
    }
}

fn symmetrise(h: &mut [f64], n: usize) {
    for j in 0..n {
        for k in 0..j {
            h[k * n + j] = h[j * n + k];
        }
    }
}

impl<'p> Kkt<'p> {
    fn new(p: &'p Scaled, it: &Iterate) -> Option<Kkt<'p>> {
        let n = p.n;
        let mut scalings = Vec::with_capacity(p.cones.len());
        let mut wa = vec![0.0; p.m * n];
        let mut col = vec![0.0; 0];
        let mut out = vec![0.0; 0];
        for c in &p.cones {
            let r = c.range();
            let w = Scaling::of(c, &it.s[r.clone()], &it.y[r.clone()])?;
            col.resize(r.len(), 0.0);
            out.resize(r.len(), 0.0);
            for j in 0..n {
                for (t, i) in r.clone().enumerate() {
                    col[t] = p.a[i * n + j];
                }
                w.apply(&col, &mut out, true);
                for (t, i) in r.clone().enumerate() {
                    wa[i * n + j] = out[t];
                }
            }
            scalings.push(w);
        }
        let mut hmat = vec![0.0; n * n];
        for i in 0..p.m {
            let r = &wa[i * n..(i + 1) * n];
            for j in 0..n {
                let rj = r[j];
                for k in 0..=j {
                    hmat[j * n + k] += rj * r[k];
                }
            }
        }
        symmetrise(&mut hmat, n);
        let l = cholesky(&hmat, n)?;
        Some(Kkt {
            p,
            scalings,
            wa,
            l,
            hmat,
        })
    }

    /// y = W x (or W⁻¹ x) over all cones.
    fn scale(&self, x: &[f64], out: &mut [f64], inverse: bool) {
        for (c, w) in self.p.cones.iter().zip(&self.scalings) {
            let r = c.range();
            w.apply(&x[r.clone()], &mut out[r], inverse);
        }
    }

    /// Solves Aᵀdy = −rd, A dz + ds = −rp, W⁻¹ds + W dy = t.
    fn solve(&self, rp: &[f64], rd: &[f64], t: &[f64], step: &mut Iterate) {
        let (m, n) = (self.p.m, self.p.n);
        let mut u = vec![0.0; m];
        self.scale(rp, &mut u, true);
        for (u, t) in u.iter_mut().zip(t) {
            *u += t;
        }
        let mut rhs = vec![0.0; n];
        for (i, ui) in u.iter().enumerate() {
            for (r, a) in rhs.iter_mut().zip(&self.wa[i * n..(i + 1) * n]) {
                *r -= a * ui;
            }
        }
        for (r, d) in rhs.iter_mut().zip(rd) {
            *r -= d;
        }
        let mut dz = rhs.clone();
        cholesky_solve(&self.l, n, &mut dz);
        // One step of iterative refinement against the unshifted matrix.
        let mut res = rhs;
        for j in 0..n {
            res[j] -= dot(&self.hmat[j * n..(j + 1) * n], &dz);
        }
        cholesky_solve(&self.l, n, &mut res);
        for (d, r) in dz.iter_mut().zip(&res) {
            *d += r;
        }
        let mut v = u;
        for (i, vi) in v.iter_mut().enumerate() {
            *vi += dot(&self.wa[i * n..(i + 1) * n], &dz);
        }
        self.scale(&v, &mut step.y, true);
        self.p.a_times(&dz, &mut step.s);
        for (ds, r) in step.s.iter_mut().zip(rp) {
            *ds = -(*ds + r);
        }
        step.z = dz;
    }

    /// λ = W y.
    fn lambda(&self, y: &[f64]) -> Vec<f64> {
        let mut l = vec![0.0; y.len()];
        self.scale(y, &mut l, false);
        l
    }
}

/// Largest step in (0, 1] keeping s and y inside the cone, times
/// [`STEP_FRACTION`] when the boundary is within reach.
fn step_length(p: &Scaled, it: &Iterate, d: &Iterate) -> f64 {
    let mut alpha = f64::INFINITY;
    for c in &p.cones {
        let r = c.range();
        alpha = max_step(c, &it.s[r.clone()], &d.s[r.clone()], alpha);
        alpha = max_step(c, &it.y[r.clone()], &d.y[r], alpha);
    }
    (STEP_FRACTION * alpha).min(1.0)
}

/// Solves the program; `None` when the method cannot certify a solution
/// to [`TOL`] (the caller then uses a general solver).
pub(crate) fn solve_dense_conic(problem: &DenseConic) -> Option<Vec<f64>> {
    if problem.n > MAX_VARIABLES || !covers_rows(problem) {
        return None;
    }
    let p = Scaled::new(problem)?;
    let mut it = p.initial()?;
    let (m, n) = (p.m, p.n);
    let hnorm = p.h.iter().fold(0.0f64, |a, v| a.max(v.abs())).max(1.0);
    let qnorm = p.q.iter().fold(0.0f64, |a, v| a.max(v.abs())).max(1.0);
    let degree = p.degree();
    let mut rp = vec![0.0; m];
    let mut rd = vec![0.0; n];
    let mut step = Iterate {
        z: vec![0.0; n],
        s: vec![0.0; m],
        y: vec![0.0; m],
    };
    for _ in 0..MAX_ITERATIONS {
        p.a_times(&it.z, &mut rp);
        for ((r, s), h) in rp.iter_mut().zip(&it.s).zip(&p.h) {
            *r += s - h;
        }
        p.at_times(&it.y, &mut rd);
        for (r, q) in rd.iter_mut().zip(&p.q) {
            *r += q;
        }
        let gap = dot(&it.s, &it.y);
        let pcost = dot(&p.q, &it.z);
        let inf = |v: &[f64]| v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        if !(gap.is_finite() && pcost.is_finite()) {
            return None;
        }
        if inf(&rp) <= TOL * hnorm && inf(&rd) <= TOL * qnorm && gap <= TOL * pcost.abs().max(1.0) {
            return Some(it.z.iter().zip(&p.col).map(|(z, c)| z * c).collect());
        }
        let kkt = Kkt::new(&p, &it)?;
        let lambda = kkt.lambda(&it.y);
        let mu = gap / degree;
        // Predictor: complementarity target λ ∘ λ → 0.
        let mut t = vec![0.0; m];
        let mut lsq = vec![0.0; m];
        for c in &p.cones {
            let r = c.range();
            product(
                c,
                &lambda[r.clone()],
                &lambda[r.clone()],
                &mut lsq[r.clone()],
            );
        }
        let neg: Vec<f64> = lsq.iter().map(|v| -v).collect();
        for c in &p.cones {
            let r = c.range();
            divide(c, &lambda[r.clone()], &neg[r.clone()], &mut t[r]);
        }
        kkt.solve(&rp, &rd, &t, &mut step);
        let alpha = step_length(&p, &it, &step);
        let sy: f64 = (0..m)
            .map(|i| (it.s[i] + alpha * step.s[i]) * (it.y[i] + alpha * step.y[i]))
            .sum();
        let sigma = (sy / gap).clamp(0.0, 1.0).powi(3);
        // Corrector: − λ∘λ − (W⁻¹Δs_a)∘(WΔy_a) + σμe.
        let mut ws = vec![0.0; m];
        let mut wy = vec![0.0; m];
        kkt.scale(&step.s, &mut ws, true);
        kkt.scale(&step.y, &mut wy, false);
        let mut d = vec![0.0; m];
        let mut cross = vec![0.0; m];
        for c in &p.cones {
            let r = c.range();
            product(c, &ws[r.clone()], &wy[r.clone()], &mut cross[r.clone()]);
        }
        for i in 0..m {
            d[i] = -lsq[i] - cross[i];
        }
        p.add_identity(&mut d, sigma * mu);
        for c in &p.cones {
            let r = c.range();
            divide(c, &lambda[r.clone()], &d[r.clone()], &mut t[r]);
        }
        kkt.solve(&rp, &rd, &t, &mut step);
        let alpha = step_length(&p, &it, &step);
        if !(alpha > 0.0 && alpha.is_finite()) {
            return None;
        }
        for (z, d) in it.z.iter_mut().zip(&step.z) {
            *z += alpha * d;
        }
        for (s, d) in it.s.iter_mut().zip(&step.s) {
            *s += alpha * d;
        }
        for (y, d) in it.y.iter_mut().zip(&step.y) {
            *y += alpha * d;
        }
        if it.z.iter().any(|v| !v.is_finite() || v.abs() > 1e30) {
            return None;
        }
    }
    None
}

/// Whether the cones cover the rows exactly once, in order.
fn covers_rows(p: &DenseConic) -> bool {
    let mut next = 0;
    for c in p.cones {
        let r = c.range();
        if r.start != next || r.is_empty() {
            return false;
        }
        next = r.end;
    }
    next == p.h.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nt_scaling_maps_y_and_s_to_one_point() {
        let cone = Cone::SecondOrder { start: 0, dim: 3 };
        let s = [2.0, 0.5, -1.0];
        let y = [3.0, -1.0, 1.5];
        let w = Scaling::of(&cone, &s, &y).expect("interior");
        let mut wy = [0.0; 3];
        let mut winv_s = [0.0; 3];
        w.apply(&y, &mut wy, false);
        w.apply(&s, &mut winv_s, true);
        for i in 0..3 {
            assert!((wy[i] - winv_s[i]).abs() < 1e-12, "{wy:?} vs {winv_s:?}");
        }
        let mut back = [0.0; 3];
        w.apply(&wy, &mut back, true);
        for i in 0..3 {
            assert!((back[i] - y[i]).abs() < 1e-12, "W⁻¹W y = {back:?}");
        }
    }

    #[test]
    fn jordan_division_inverts_the_product() {
        let cone = Cone::SecondOrder { start: 0, dim: 3 };
        let l = [2.0, 0.3, -0.7];
        let x = [0.4, -1.2, 2.5];
        let mut d = [0.0; 3];
        product(&cone, &l, &x, &mut d);
        let mut back = [0.0; 3];
        divide(&cone, &l, &d, &mut back);
        for i in 0..3 {
            assert!((back[i] - x[i]).abs() < 1e-12, "{back:?}");
        }
    }

    #[test]
    fn solves_a_cone_program_in_closed_form() {
        // max x₁ + x₂ subject to ‖(x₁, x₂)‖ ≤ 1: x = (1/√2, 1/√2).
        let a = [0.0, 0.0, -1.0, 0.0, 0.0, -1.0];
        let cones = [Cone::SecondOrder { start: 0, dim: 3 }];
        let p = DenseConic {
            n: 2,
            a: &a,
            h: &[1.0, 0.0, 0.0],
            q: &[-1.0, -1.0],
            cones: &cones,
        };
        let z = solve_dense_conic(&p).expect("solved");
        let r = std::f64::consts::FRAC_1_SQRT_2;
        assert!((z[0] - r).abs() < 1e-7 && (z[1] - r).abs() < 1e-7, "{z:?}");
    }

    #[test]
    fn solves_an_lp_with_a_degenerate_vertex() {
        // min −x − y, x ≤ 1, y ≤ 1, x + y ≤ 2 (three active rows), x, y ≥ 0.
        let a = [1.0, 0.0, 0.0, 1.0, 1.0, 1.0, -1.0, 0.0, 0.0, -1.0];
        let cones = [Cone::Nonnegative { start: 0, dim: 5 }];
        let p = DenseConic {
            n: 2,
            a: &a,
            h: &[1.0, 1.0, 2.0, 0.0, 0.0],
            q: &[-1.0, -1.0],
            cones: &cones,
        };
        let z = solve_dense_conic(&p).expect("solved");
        assert!(
            (z[0] - 1.0).abs() < 1e-7 && (z[1] - 1.0).abs() < 1e-7,
            "{z:?}"
        );
    }

    #[test]
    fn declines_infeasible_and_unbounded_programs() {
        // x ≤ −1 and x ≥ 0.
        let cones = [Cone::Nonnegative { start: 0, dim: 2 }];
        let p = DenseConic {
            n: 1,
            a: &[1.0, -1.0],
            h: &[-1.0, 0.0],
            q: &[1.0],
            cones: &cones,
        };
        assert!(solve_dense_conic(&p).is_none());
        // min −x, x ≥ 0 only.
        let cones = [Cone::Nonnegative { start: 0, dim: 1 }];
        let p = DenseConic {
            n: 1,
            a: &[-1.0],
            h: &[0.0],
            q: &[-1.0],
            cones: &cones,
        };
        assert!(solve_dense_conic(&p).is_none());
    }
}
