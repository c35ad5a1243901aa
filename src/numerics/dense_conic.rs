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

/// The cones as the iteration kernels sweep them: the nonnegative rows of
/// one cone, or a run of `count` consecutive second-order cones of one
/// dimension (η of the k-th in `eta[cone + k]`). Runs of dimension 3 (the
/// subproblems' cap and M_t rows) go through fixed-size kernels, with the
/// same operations in the same order as the general ones.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Block {
    Nonnegative {
        start: usize,
        dim: usize,
    },
    SecondOrder {
        start: usize,
        dim: usize,
        count: usize,
        cone: usize,
    },
}

impl Block {
    fn rows(&self) -> std::ops::Range<usize> {
        match *self {
            Block::Nonnegative { start, dim } => start..start + dim,
            Block::SecondOrder {
                start, dim, count, ..
            } => start..start + dim * count,
        }
    }
}

/// The blocks of `cones` (which cover the rows in order).
fn blocks_of(cones: &[Cone]) -> Vec<Block> {
    let mut out: Vec<Block> = Vec::new();
    for (i, c) in cones.iter().enumerate() {
        match (*c, out.last_mut()) {
            (
                Cone::SecondOrder { start, dim },
                Some(Block::SecondOrder {
                    start: s0,
                    dim: d0,
                    count,
                    ..
                }),
            ) if *d0 == dim && *s0 + dim * *count == start => *count += 1,
            (Cone::SecondOrder { start, dim }, _) => out.push(Block::SecondOrder {
                start,
                dim,
                count: 1,
                cone: i,
            }),
            (Cone::Nonnegative { start, dim }, _) => out.push(Block::Nonnegative { start, dim }),
        }
    }
    out
}

/// The dimension of a run's cones: `D` when it is fixed (3), else `dim`.
#[inline(always)]
fn run_dim<const D: usize>(dim: usize) -> usize {
    if D == 0 {
        dim
    } else {
        D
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

/// Nesterov–Todd scalings W of every cone at (s, y) (W y = W⁻¹ s = λ),
/// stored flat: on nonnegative rows W = diag(w); on a second-order cone
/// W = η[v₀ v₁ᵀ; v₁ I + v₁v₁ᵀ/(1 + v₀)] with vᵀJv = 1, J = diag(1, −1, …),
/// so W² = η²(2vvᵀ − J); v sits in the cone's rows of `w`.
struct Scalings {
    w: Vec<f64>,
    /// 1/w on nonnegative rows (W⁻¹ applied by products, not divisions).
    winv: Vec<f64>,
    /// η per cone (unused for nonnegative cones).
    eta: Vec<f64>,
}

impl Scalings {
    /// Room for `m` rows in `cones` cones.
    fn zeros(m: usize, cones: usize) -> Self {
        Scalings {
            w: vec![0.0; m],
            winv: vec![0.0; m],
            eta: vec![0.0; cones],
        }
    }

    /// The scalings at (s, y); false when either leaves the cone's interior.
    fn update(&mut self, blocks: &[Block], s: &[f64], y: &[f64]) -> bool {
        for b in blocks {
            let r = b.rows();
            let (s, y) = (&s[r.clone()], &y[r.clone()]);
            let inside = match *b {
                Block::Nonnegative { .. } => {
                    nonnegative_scalings(s, y, &mut self.w[r.clone()], &mut self.winv[r])
                }
                Block::SecondOrder {
                    dim, count, cone, ..
                } => {
                    let (w, eta) = (&mut self.w[r], &mut self.eta[cone..cone + count]);
                    if dim == 3 {
                        soc_scalings::<3>(dim, s, y, w, eta)
                    } else {
                        soc_scalings::<0>(dim, s, y, w, eta)
                    }
                }
            };
            if !inside {
                return false;
            }
        }
        true
    }

    /// out = W x (`inverse`: W⁻¹ x) over all cones.
    fn apply(&self, blocks: &[Block], x: &[f64], out: &mut [f64], inverse: bool) {
        for b in blocks {
            let r = b.rows();
            let (x, o) = (&x[r.clone()], &mut out[r.clone()]);
            match *b {
                Block::Nonnegative { .. } => {
                    let scale = if inverse { &self.winv[r] } else { &self.w[r] };
                    for ((o, x), f) in o.iter_mut().zip(x).zip(scale) {
                        *o = x * f;
                    }
                }
                Block::SecondOrder {
                    dim, count, cone, ..
                } => {
                    let (w, eta) = (&self.w[r], &self.eta[cone..cone + count]);
                    if dim == 3 {
                        soc_apply_run::<3>(dim, eta, w, x, o, inverse);
                    } else {
                        soc_apply_run::<0>(dim, eta, w, x, o, inverse);
                    }
                }
            }
        }
    }
}

/// w = √(s/y) and 1/w on nonnegative rows; false when a row leaves the
/// interior.
fn nonnegative_scalings(s: &[f64], y: &[f64], w: &mut [f64], winv: &mut [f64]) -> bool {
    for (((w, wi), s), y) in w.iter_mut().zip(winv).zip(s).zip(y) {
        *w = (s / y).sqrt();
        *wi = 1.0 / *w;
        if !(w.is_finite() && *w > 0.0 && wi.is_finite()) {
            return false;
        }
    }
    true
}

/// The scalings of a run of second-order cones (dimension
/// [`run_dim`]`::<D>(dim)`); false when one leaves the interior.
fn soc_scalings<const D: usize>(
    dim: usize,
    s: &[f64],
    y: &[f64],
    w: &mut [f64],
    eta: &mut [f64],
) -> bool {
    let d = run_dim::<D>(dim);
    let cones = s.chunks_exact(d).zip(y.chunks_exact(d));
    for ((s, y), (w, eta)) in cones.zip(w.chunks_exact_mut(d).zip(eta)) {
        if !soc_scaling(s, y, w, eta) {
            return false;
        }
    }
    true
}

/// The Nesterov–Todd scaling (v in `w`, η) of one second-order cone at
/// (s, y); false when either leaves the interior.
#[inline(always)]
fn soc_scaling(s: &[f64], y: &[f64], w: &mut [f64], eta: &mut f64) -> bool {
    let (Some(sn), Some(yn)) = (soc_norm(s), soc_norm(y)) else {
        return false;
    };
    let gamma = ((1.0 + dot(s, y) / (sn * yn)) / 2.0).sqrt();
    w[0] = (s[0] / sn + y[0] / yn) / (2.0 * gamma);
    for i in 1..w.len() {
        w[i] = (s[i] / sn - y[i] / yn) / (2.0 * gamma);
    }
    *eta = (sn / yn).sqrt();
    eta.is_finite() && *eta > 0.0 && w.iter().all(|v| v.is_finite())
}

/// W x (or W⁻¹ x) on a run of second-order cones (dimension
/// [`run_dim`]`::<D>(dim)`, η per cone, v in `w`).
fn soc_apply_run<const D: usize>(
    dim: usize,
    eta: &[f64],
    w: &[f64],
    x: &[f64],
    out: &mut [f64],
    inverse: bool,
) {
    let d = run_dim::<D>(dim);
    let cones = w.chunks_exact(d).zip(x.chunks_exact(d));
    for ((v, x), (o, &eta)) in cones.zip(out.chunks_exact_mut(d).zip(eta)) {
        soc_apply(eta, v, x, o, inverse);
    }
}

/// W x (or W⁻¹ x = J W J x / η²) on one second-order cone.
#[inline(always)]
fn soc_apply(eta: f64, v: &[f64], x: &[f64], out: &mut [f64], inverse: bool) {
    let sign = if inverse { -1.0 } else { 1.0 };
    let f = if inverse { 1.0 / eta } else { eta };
    let v1x1 = dot(&v[1..], &x[1..]);
    out[0] = f * (v[0] * x[0] + sign * v1x1);
    let c = sign * x[0] + v1x1 / (1.0 + v[0]);
    for i in 1..x.len() {
        out[i] = f * (x[i] + c * v[i]);
    }
}

/// Σ aᵢbᵢ over the shorter length, in four interleaved partial sums (so
/// the compiler can keep them in vector registers).
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..4 {
            acc[i] += x[i] * y[i];
        }
    }
    let tail: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// out += t·x.
fn axpy(t: f64, x: &[f64], out: &mut [f64]) {
    out.iter_mut().zip(x).for_each(|(o, x)| *o += t * x);
}

/// √(x₀² − ‖x₁‖²) for x strictly inside the cone.
#[inline(always)]
fn soc_norm(x: &[f64]) -> Option<f64> {
    let t = x[1..].iter().map(|v| v * v).sum::<f64>().sqrt();
    if x[0] <= t {
        return None;
    }
    let d = ((x[0] - t) * (x[0] + t)).sqrt();
    (d.is_finite() && d > 0.0).then_some(d)
}

/// The Jordan product u ∘ v on one second-order cone.
#[inline(always)]
fn soc_product(u: &[f64], v: &[f64], out: &mut [f64]) {
    out[0] = dot(u, v);
    for i in 1..u.len() {
        out[i] = u[0] * v[i] + v[0] * u[i];
    }
}

/// x with λ ∘ x = d on one second-order cone (λ inside it).
#[inline(always)]
fn soc_divide(lambda: &[f64], d: &[f64], out: &mut [f64]) {
    let l0 = lambda[0];
    let l1d1 = dot(&lambda[1..], &d[1..]);
    let det = lambda[0] * lambda[0] - dot(&lambda[1..], &lambda[1..]);
    let x0 = (l0 * d[0] - l1d1) / det;
    out[0] = x0;
    for i in 1..d.len() {
        out[i] = (d[i] - x0 * lambda[i]) / l0;
    }
}

/// Largest α ≤ `cap` with x + α dx ≥ 0 (x > 0).
fn nonnegative_max_step(x: &[f64], dx: &[f64], cap: f64) -> f64 {
    // x + α·dx ≥ 0 binds where dx < 0 at α = x/(−dx); dividing only where
    // that beats the best so far (x/(−dx) < α ⇔ x < α·(−dx)).
    let mut alpha = cap;
    for (&x, &d) in x.iter().zip(dx) {
        if d < 0.0 && x < alpha * -d {
            alpha = x / -d;
        }
    }
    alpha
}

/// Largest α ≤ `cap` with x + α dx in one second-order cone (x inside it).
#[inline(always)]
fn soc_max_step(x: &[f64], dx: &[f64], cap: f64) -> f64 {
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

/// Largest α ≤ `cap` keeping s + α ds and y + α dy in a run of
/// second-order cones (dimension [`run_dim`]`::<D>(dim)`), cone by cone.
fn soc_run_max_step<const D: usize>(dim: usize, it: [&[f64]; 2], d: [&[f64]; 2], cap: f64) -> f64 {
    let n = run_dim::<D>(dim);
    let mut alpha = cap;
    let s = it[0].chunks_exact(n).zip(d[0].chunks_exact(n));
    for ((s, ds), (y, dy)) in s.zip(it[1].chunks_exact(n).zip(d[1].chunks_exact(n))) {
        alpha = soc_max_step(s, ds, alpha);
        alpha = soc_max_step(y, dy, alpha);
    }
    alpha
}

/// u ∘ v (`divide`: x with u ∘ x = v) on a run of second-order cones
/// (dimension [`run_dim`]`::<D>(dim)`).
fn soc_run_jordan<const D: usize>(dim: usize, u: &[f64], v: &[f64], out: &mut [f64], divide: bool) {
    let n = run_dim::<D>(dim);
    let cones = u.chunks_exact(n).zip(v.chunks_exact(n));
    for ((u, v), o) in cones.zip(out.chunks_exact_mut(n)) {
        if divide {
            soc_divide(u, v, o);
        } else {
            soc_product(u, v, o);
        }
    }
}

/// Dense Cholesky factor (lower, row-major n × n, into `l`) of a
/// symmetric positive definite matrix, with a relative diagonal shift of
/// 1e-13 that keeps rank-deficient normal equations factorable.
fn cholesky(h: &[f64], n: usize, l: &mut [f64]) -> Option<()> {
    let scale = (0..n).map(|i| h[i * n + i]).fold(0.0f64, f64::max);
    if !(scale.is_finite() && scale > 0.0) {
        return None;
    }
    let shift = 1e-13 * scale;
    l.iter_mut().for_each(|v| *v = 0.0);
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
    Some(())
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

/// A primal–dual point (or a step).
struct Iterate {
    z: Vec<f64>,
    s: Vec<f64>,
    y: Vec<f64>,
}

impl Iterate {
    fn zeros(m: usize, n: usize) -> Self {
        Iterate {
            z: vec![0.0; n],
            s: vec![0.0; m],
            y: vec![0.0; m],
        }
    }
}

/// The program after row and column scaling.
struct Scaled {
    m: usize,
    n: usize,
    /// Column-major m × n (column j at `j·m..(j + 1)·m`).
    a: Vec<f64>,
    h: Vec<f64>,
    q: Vec<f64>,
    cones: Vec<Cone>,
    blocks: Vec<Block>,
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
        let row_norm2 = |a: &[f64], i: usize| dot(&a[i * n..(i + 1) * n], &a[i * n..(i + 1) * n]);
        for cone in p.cones {
            let r = cone.range();
            let block = match cone {
                Cone::Nonnegative { .. } => None,
                Cone::SecondOrder { .. } => Some(
                    r.clone()
                        .map(|i| row_norm2(&a, i))
                        .fold(0.0, f64::max)
                        .sqrt(),
                ),
            };
            for i in r {
                let norm = block.unwrap_or_else(|| row_norm2(&a, i).sqrt());
                let d = if norm > 0.0 && norm.is_finite() {
                    1.0 / norm
                } else {
                    1.0
                };
                a[i * n..(i + 1) * n].iter_mut().for_each(|v| *v *= d);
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
        let mut columns = vec![0.0; m * n];
        for (i, row) in a.chunks_exact(n).enumerate() {
            for j in 0..n {
                columns[j * m + i] = row[j] * col[j];
            }
        }
        let q: Vec<f64> = p.q.iter().zip(&col).map(|(q, c)| q * c).collect();
        let all = columns.iter().chain(&h).chain(&q).all(|v| v.is_finite());
        all.then(|| Scaled {
            m,
            n,
            a: columns,
            h,
            q,
            cones: p.cones.to_vec(),
            blocks: blocks_of(p.cones),
            col,
        })
    }

    fn a_times(&self, z: &[f64], out: &mut [f64]) {
        out.iter_mut().for_each(|o| *o = 0.0);
        for (zj, column) in z.iter().zip(self.a.chunks_exact(self.m)) {
            axpy(*zj, column, out);
        }
    }

    fn at_times(&self, y: &[f64], out: &mut [f64]) {
        for (o, column) in out.iter_mut().zip(self.a.chunks_exact(self.m)) {
            *o = dot(column, y);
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

    /// The cone's Jordan product u ∘ v, cone by cone.
    fn product(&self, u: &[f64], v: &[f64], out: &mut [f64]) {
        self.jordan(u, v, out, false);
    }

    /// x with λ ∘ x = d, cone by cone.
    fn divide(&self, lambda: &[f64], d: &[f64], out: &mut [f64]) {
        self.jordan(lambda, d, out, true);
    }

    /// u ∘ v, or with `divide` x with u ∘ x = v.
    fn jordan(&self, u: &[f64], v: &[f64], out: &mut [f64], divide: bool) {
        for b in &self.blocks {
            let r = b.rows();
            let (u, v, o) = (&u[r.clone()], &v[r.clone()], &mut out[r]);
            match *b {
                Block::Nonnegative { .. } => {
                    for ((o, a), b) in o.iter_mut().zip(u).zip(v) {
                        *o = if divide { b / a } else { a * b };
                    }
                }
                Block::SecondOrder { dim, .. } if dim == 3 => {
                    soc_run_jordan::<3>(dim, u, v, o, divide);
                }
                Block::SecondOrder { dim, .. } => soc_run_jordan::<0>(dim, u, v, o, divide),
            }
        }
    }

    /// The least-squares start: z minimising ‖Az − h‖, s = h − Az and the
    /// least-norm y with Aᵀy = −q, each shifted into the cone's interior.
    fn initial(&self, work: &mut Work) -> Option<Iterate> {
        let (m, n) = (self.m, self.n);
        gram(&self.a, m, n, &mut work.hmat);
        cholesky(&work.hmat, n, &mut work.l)?;
        let mut z = vec![0.0; n];
        self.at_times(&self.h, &mut z);
        cholesky_solve(&work.l, n, &mut z);
        let mut s = vec![0.0; m];
        self.a_times(&z, &mut s);
        s.iter_mut().zip(&self.h).for_each(|(s, h)| *s = h - *s);
        let mut w: Vec<f64> = self.q.iter().map(|q| -q).collect();
        cholesky_solve(&work.l, n, &mut w);
        let mut y = vec![0.0; m];
        self.a_times(&w, &mut y);
        self.push_inside(&mut s);
        self.push_inside(&mut y);
        Some(Iterate { z, s, y })
    }
}

/// MᵀM (n × n, row-major) of a column-major m × n matrix M.
fn gram(columns: &[f64], m: usize, n: usize, out: &mut [f64]) {
    for j in 0..n {
        for k in 0..=j {
            let v = dot(&columns[j * m..(j + 1) * m], &columns[k * m..(k + 1) * m]);
            out[j * n + k] = v;
            out[k * n + j] = v;
        }
    }
}

/// Every array an iteration needs, allocated once per solve.
struct Work {
    scalings: Scalings,
    /// W⁻¹A (column-major m × n), its Gram matrix and Cholesky factor.
    wa: Vec<f64>,
    hmat: Vec<f64>,
    l: Vec<f64>,
    rp: Vec<f64>,
    rd: Vec<f64>,
    lambda: Vec<f64>,
    lsq: Vec<f64>,
    t: Vec<f64>,
    d: Vec<f64>,
    u: Vec<f64>,
    ws: Vec<f64>,
    wy: Vec<f64>,
    rhs: Vec<f64>,
    res: Vec<f64>,
    step: Iterate,
}

impl Work {
    fn new(p: &Scaled) -> Work {
        let (m, n) = (p.m, p.n);
        Work {
            scalings: Scalings::zeros(m, p.cones.len()),
            wa: vec![0.0; m * n],
            hmat: vec![0.0; n * n],
            l: vec![0.0; n * n],
            rp: vec![0.0; m],
            rd: vec![0.0; n],
            lambda: vec![0.0; m],
            lsq: vec![0.0; m],
            t: vec![0.0; m],
            d: vec![0.0; m],
            u: vec![0.0; m],
            ws: vec![0.0; m],
            wy: vec![0.0; m],
            rhs: vec![0.0; n],
            res: vec![0.0; n],
            step: Iterate::zeros(m, n),
        }
    }

    /// The scalings at `it`, W⁻¹A, and the Cholesky factor of the normal
    /// matrix (W⁻¹A)ᵀ(W⁻¹A); false on a numerical breakdown.
    fn factor(&mut self, p: &Scaled, it: &Iterate) -> bool {
        let n = p.n;
        if !self.scalings.update(&p.blocks, &it.s, &it.y) {
            return false;
        }
        let m = p.m;
        for (src, dst) in p.a.chunks_exact(m).zip(self.wa.chunks_exact_mut(m)) {
            self.scalings.apply(&p.blocks, src, dst, true);
        }
        gram(&self.wa, m, n, &mut self.hmat);
        cholesky(&self.hmat, n, &mut self.l).is_some()
    }

    /// The Newton step for the target `t` (W⁻¹Δs + WΔy = t) into
    /// `self.step`: AᵀΔy = −rd, AΔz + Δs = −rp.
    fn solve(&mut self, p: &Scaled) {
        let n = p.n;
        self.scalings.apply(&p.blocks, &self.rp, &mut self.u, true);
        self.u.iter_mut().zip(&self.t).for_each(|(u, t)| *u += t);
        self.rhs.iter_mut().zip(&self.rd).for_each(|(r, d)| *r = -d);
        for (r, column) in self.rhs.iter_mut().zip(self.wa.chunks_exact(p.m)) {
            *r -= dot(column, &self.u);
        }
        let dz = &mut self.step.z;
        dz.copy_from_slice(&self.rhs);
        cholesky_solve(&self.l, n, dz);
        // One step of iterative refinement against the unshifted matrix.
        for j in 0..n {
            self.res[j] = self.rhs[j] - dot(&self.hmat[j * n..(j + 1) * n], dz);
        }
        cholesky_solve(&self.l, n, &mut self.res);
        dz.iter_mut().zip(&self.res).for_each(|(d, r)| *d += r);
        for (dzj, column) in dz.iter().zip(self.wa.chunks_exact(p.m)) {
            axpy(*dzj, column, &mut self.u);
        }
        self.scalings
            .apply(&p.blocks, &self.u, &mut self.step.y, true);
        p.a_times(dz, &mut self.step.s);
        self.step
            .s
            .iter_mut()
            .zip(&self.rp)
            .for_each(|(ds, r)| *ds = -(*ds + r));
    }
}

/// Largest step in (0, 1] keeping s and y inside the cone, times
/// [`STEP_FRACTION`] when the boundary is within reach.
fn step_length(p: &Scaled, it: &Iterate, d: &Iterate) -> f64 {
    let mut alpha = f64::INFINITY;
    for b in &p.blocks {
        let r = b.rows();
        let its = [&it.s[r.clone()], &it.y[r.clone()]];
        let ds = [&d.s[r.clone()], &d.y[r]];
        alpha = match *b {
            Block::Nonnegative { .. } => {
                let a = nonnegative_max_step(its[0], ds[0], alpha);
                nonnegative_max_step(its[1], ds[1], a)
            }
            Block::SecondOrder { dim, .. } if dim == 3 => {
                soc_run_max_step::<3>(dim, its, ds, alpha)
            }
            Block::SecondOrder { dim, .. } => soc_run_max_step::<0>(dim, its, ds, alpha),
        };
    }
    (STEP_FRACTION * alpha).min(1.0)
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, x| a.max(x.abs()))
}

/// Solves the program; `None` when the method cannot certify a solution
/// to [`TOL`] (the caller then uses a general solver).
pub(crate) fn solve_dense_conic(problem: &DenseConic) -> Option<Vec<f64>> {
    if problem.n > MAX_VARIABLES || !covers_rows(problem) {
        return None;
    }
    let p = Scaled::new(problem)?;
    let mut work = Work::new(&p);
    let mut it = p.initial(&mut work)?;
    let hnorm = inf_norm(&p.h).max(1.0);
    let qnorm = inf_norm(&p.q).max(1.0);
    let degree = p.degree();
    for _ in 0..MAX_ITERATIONS {
        p.a_times(&it.z, &mut work.rp);
        for ((r, s), h) in work.rp.iter_mut().zip(&it.s).zip(&p.h) {
            *r += s - h;
        }
        p.at_times(&it.y, &mut work.rd);
        work.rd.iter_mut().zip(&p.q).for_each(|(r, q)| *r += q);
        let gap = dot(&it.s, &it.y);
        let pcost = dot(&p.q, &it.z);
        if !(gap.is_finite() && pcost.is_finite()) {
            return None;
        }
        if inf_norm(&work.rp) <= TOL * hnorm
            && inf_norm(&work.rd) <= TOL * qnorm
            && gap <= TOL * pcost.abs().max(1.0)
        {
            return Some(it.z.iter().zip(&p.col).map(|(z, c)| z * c).collect());
        }
        let alpha = mehrotra_step(&p, &mut work, &it, gap / degree)?;
        let d = &work.step;
        it.z.iter_mut().zip(&d.z).for_each(|(z, d)| *z += alpha * d);
        it.s.iter_mut().zip(&d.s).for_each(|(s, d)| *s += alpha * d);
        it.y.iter_mut().zip(&d.y).for_each(|(y, d)| *y += alpha * d);
        if it.z.iter().any(|v| !v.is_finite() || v.abs() > 1e30) {
            return None;
        }
    }
    None
}

/// One predictor–corrector step at `it` (residuals in `work.rp`,
/// `work.rd`; μ = sᵀy/degree): the combined direction in `work.step` and
/// its length, `None` on a breakdown.
fn mehrotra_step(p: &Scaled, work: &mut Work, it: &Iterate, mu: f64) -> Option<f64> {
    if !work.factor(p, it) {
        return None;
    }
    work.scalings
        .apply(&p.blocks, &it.y, &mut work.lambda, false);
    // Predictor: complementarity target λ ∘ λ → 0.
    p.product(&work.lambda, &work.lambda, &mut work.lsq);
    work.d.iter_mut().zip(&work.lsq).for_each(|(d, l)| *d = -l);
    p.divide(&work.lambda, &work.d, &mut work.t);
    work.solve(p);
    let alpha = step_length(p, it, &work.step);
    let sy: f64 = (0..p.m)
        .map(|i| (it.s[i] + alpha * work.step.s[i]) * (it.y[i] + alpha * work.step.y[i]))
        .sum();
    let sigma = (sy / dot(&it.s, &it.y)).clamp(0.0, 1.0).powi(3);
    // Corrector: −λ∘λ − (W⁻¹Δs_a)∘(WΔy_a) + σμe.
    work.scalings
        .apply(&p.blocks, &work.step.s, &mut work.ws, true);
    work.scalings
        .apply(&p.blocks, &work.step.y, &mut work.wy, false);
    p.product(&work.ws, &work.wy, &mut work.d);
    work.d
        .iter_mut()
        .zip(&work.lsq)
        .for_each(|(d, l)| *d = -l - *d);
    p.add_identity(&mut work.d, sigma * mu);
    p.divide(&work.lambda, &work.d, &mut work.t);
    work.solve(p);
    let alpha = step_length(p, it, &work.step);
    (alpha > 0.0 && alpha.is_finite()).then_some(alpha)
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
        let cones = blocks_of(&[Cone::SecondOrder { start: 0, dim: 3 }]);
        let s = [2.0, 0.5, -1.0];
        let y = [3.0, -1.0, 1.5];
        let mut w = Scalings::zeros(3, 1);
        assert!(w.update(&cones, &s, &y), "interior");
        let mut wy = [0.0; 3];
        let mut winv_s = [0.0; 3];
        w.apply(&cones, &y, &mut wy, false);
        w.apply(&cones, &s, &mut winv_s, true);
        for i in 0..3 {
            assert!((wy[i] - winv_s[i]).abs() < 1e-12, "{wy:?} vs {winv_s:?}");
        }
        let mut back = [0.0; 3];
        w.apply(&cones, &wy, &mut back, true);
        for i in 0..3 {
            assert!((back[i] - y[i]).abs() < 1e-12, "W⁻¹W y = {back:?}");
        }
    }

    #[test]
    fn jordan_division_inverts_the_product() {
        let l = [2.0, 0.3, -0.7];
        let x = [0.4, -1.2, 2.5];
        let mut d = [0.0; 3];
        soc_product(&l, &x, &mut d);
        let mut back = [0.0; 3];
        soc_divide(&l, &d, &mut back);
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
