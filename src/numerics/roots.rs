//! Brent's bracketed root finder and Brent's parabolic/golden maximiser.

/// Root of `f` in the bracket `[a, b]` where `f(a)` and `f(b)` differ in sign
/// (Brent 1973, "Algorithms for Minimization without Derivatives", ch. 4).
///
/// Stops when the bracket is narrower than `2·(xtol + 4ε|x|)`; returns `None`
/// if the end values do not bracket a sign change or are not finite.
pub fn brent_root<F: FnMut(f64) -> f64>(mut f: F, a: f64, b: f64, xtol: f64) -> Option<f64> {
    let (fa, fb) = (f(a), f(b));
    brent_root_from(f, a, b, fa, fb, xtol)
}

/// [`brent_root`] with the end values `fa = f(a)` and `fb = f(b)` already
/// known (e.g. from a grid scan): two evaluations fewer.
pub(crate) fn brent_root_from<F: FnMut(f64) -> f64>(
    mut f: F,
    a: f64,
    b: f64,
    fa: f64,
    fb: f64,
    xtol: f64,
) -> Option<f64> {
    if !fa.is_finite() || !fb.is_finite() {
        return None;
    }
    if fa == 0.0 {
        return Some(a);
    }
    if fb == 0.0 {
        return Some(b);
    }
    if fa.signum() == fb.signum() {
        return None;
    }
    let mut s = RootBracket {
        a,
        b,
        c: a,
        fa,
        fb,
        fc: fa,
        d: b - a,
        e: b - a,
    };
    for _ in 0..200 {
        s.rebracket();
        let tol = 2.0 * f64::EPSILON * s.b.abs() + 0.5 * xtol;
        let m = 0.5 * (s.c - s.b);
        if m.abs() <= tol || s.fb == 0.0 {
            return Some(s.b);
        }
        s.choose_step(m, tol);
        s.a = s.b;
        s.fa = s.fb;
        s.b += if s.d.abs() > tol {
            s.d
        } else {
            tol.copysign(m)
        };
        s.fb = f(s.b);
        if !s.fb.is_finite() {
            return None;
        }
    }
    Some(s.b)
}

/// The state of Brent's root finder: `b` the best estimate, `c` the other end
/// of the bracket, `a` the previous `b` (with their `f` values), `d` the last
/// step and `e` the one before it.
struct RootBracket {
    a: f64,
    b: f64,
    c: f64,
    fa: f64,
    fb: f64,
    fc: f64,
    d: f64,
    e: f64,
}

impl RootBracket {
    /// Keeps the sign change between `b` and `c`, and `b` the end with the
    /// smaller |f|.
    fn rebracket(&mut self) {
        if self.fb.signum() == self.fc.signum() {
            self.c = self.a;
            self.fc = self.fa;
            self.d = self.b - self.a;
            self.e = self.d;
        }
        if self.fc.abs() < self.fb.abs() {
            self.a = self.b;
            self.b = self.c;
            self.c = self.a;
            self.fa = self.fb;
            self.fb = self.fc;
            self.fc = self.fa;
        }
    }

    /// Sets the step `d` from `b`: inverse quadratic interpolation or secant
    /// when it stays well inside the bracket and shrinks fast enough, else
    /// bisection (`m`, half the bracket); `tol` is the step floor.
    fn choose_step(&mut self, m: f64, tol: f64) {
        let (a, b, c, fa, fb, fc) = (self.a, self.b, self.c, self.fa, self.fb, self.fc);
        if self.e.abs() >= tol && fa.abs() > fb.abs() {
            // Inverse quadratic interpolation or secant step.
            let s = fb / fa;
            let (mut p, mut q);
            if a == c {
                p = 2.0 * m * s;
                q = 1.0 - s;
            } else {
                let qq = fa / fc;
                let r = fb / fc;
                p = s * (2.0 * m * qq * (qq - r) - (b - a) * (r - 1.0));
                q = (qq - 1.0) * (r - 1.0) * (s - 1.0);
            }
            if p > 0.0 {
                q = -q;
            } else {
                p = -p;
            }
            if 2.0 * p < (3.0 * m * q - (tol * q).abs()).min((self.e * q).abs()) {
                self.e = self.d;
                self.d = p / q;
            } else {
                self.d = m;
                self.e = m;
            }
        } else {
            self.d = m;
            self.e = m;
        }
    }
}

/// Maximiser of a unimodal `f` on `[a, b]` by Brent's method (golden-section
/// search with parabolic interpolation). Returns `(x, f(x))`.
///
/// Converges when the bracket is narrower than `2·(xtol + 10⁻³·√ε·|x|)`; for
/// a smooth peak this gives the peak value to about `xtol²` relative.
pub fn brent_maximize<F: FnMut(f64) -> f64>(mut f: F, a: f64, b: f64, xtol: f64) -> (f64, f64) {
    // Minimise g = −f; a non-finite value counts as the worst.
    let mut g = |x: f64| {
        let v = f(x);
        if v.is_finite() {
            -v
        } else {
            f64::INFINITY
        }
    };
    let (a, b) = if a < b { (a, b) } else { (b, a) };
    let x = a + GOLDEN * (b - a);
    let fx = g(x);
    let mut s = MinBracket {
        a,
        b,
        x,
        w: x,
        v: x,
        fx,
        fw: fx,
        fv: fx,
        d: 0.0,
        e: 0.0,
    };
    for _ in 0..200 {
        let xm = 0.5 * (s.a + s.b);
        let tol1 = f64::EPSILON.sqrt() * 1e-3 * s.x.abs() + xtol;
        let tol2 = 2.0 * tol1;
        if (s.x - xm).abs() <= tol2 - 0.5 * (s.b - s.a) {
            break;
        }
        s.choose_step(xm, tol1, tol2);
        let u = if s.d.abs() >= tol1 {
            s.x + s.d
        } else {
            s.x + tol1.copysign(s.d)
        };
        let fu = g(u);
        s.accept(u, fu);
    }
    (s.x, -s.fx)
}

/// The golden-section fraction (3 − √5)/2.
const GOLDEN: f64 = 0.381_966_011_250_105_1;

/// The state of Brent's minimiser: the bracket `[a, b]`, `x` the best point,
/// `w` the second best, `v` the previous `w` (with their values), `d` the
/// last step and `e` the one before it.
struct MinBracket {
    a: f64,
    b: f64,
    x: f64,
    w: f64,
    v: f64,
    fx: f64,
    fw: f64,
    fv: f64,
    d: f64,
    e: f64,
}

impl MinBracket {
    /// Sets the step `d` from `x`: the parabola through x, w and v when its
    /// vertex lies inside the bracket and the step shrinks, else a golden
    /// section into the larger half; `xm` is the bracket's midpoint and
    /// `tol1`, `tol2` the step floor and twice it.
    fn choose_step(&mut self, xm: f64, tol1: f64, tol2: f64) {
        let (a, b, x, w, v) = (self.a, self.b, self.x, self.w, self.v);
        let (fx, fw, fv) = (self.fx, self.fw, self.fv);
        let mut golden = true;
        if self.e.abs() > tol1 {
            let r = (x - w) * (fx - fv);
            let mut q = (x - v) * (fx - fw);
            let mut p = (x - v) * q - (x - w) * r;
            q = 2.0 * (q - r);
            if q > 0.0 {
                p = -p;
            }
            q = q.abs();
            let etemp = self.e;
            self.e = self.d;
            if p.abs() < (0.5 * q * etemp).abs() && p > q * (a - x) && p < q * (b - x) {
                self.d = p / q;
                let u = x + self.d;
                if u - a < tol2 || b - u < tol2 {
                    self.d = tol1.copysign(xm - x);
                }
                golden = false;
            }
        }
        if golden {
            self.e = if x >= xm { a - x } else { b - x };
            self.d = GOLDEN * self.e;
        }
    }

    /// Narrows the bracket with the new point `u` (value `fu`) and updates
    /// the best three points.
    fn accept(&mut self, u: f64, fu: f64) {
        if fu <= self.fx {
            if u >= self.x {
                self.a = self.x;
            } else {
                self.b = self.x;
            }
            self.v = self.w;
            self.fv = self.fw;
            self.w = self.x;
            self.fw = self.fx;
            self.x = u;
            self.fx = fu;
        } else {
            if u < self.x {
                self.a = u;
            } else {
                self.b = u;
            }
            if fu <= self.fw || self.w == self.x {
                self.v = self.w;
                self.fv = self.fw;
                self.w = u;
                self.fw = fu;
            } else if fu <= self.fv || self.v == self.x || self.v == self.w {
                self.v = u;
                self.fv = fu;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn root_of_cubic() {
        let r = brent_root(|x| x * x * x - 2.0, 0.0, 3.0, 1e-14).unwrap();
        assert!((r - 2f64.cbrt()).abs() < 1e-13);
    }

    #[test]
    fn no_bracket_is_none() {
        assert!(brent_root(|x| x * x + 1.0, -1.0, 1.0, 1e-12).is_none());
    }

    #[test]
    fn maximum_of_parabola() {
        let (x, fx) = brent_maximize(|x| 3.0 - (x - 0.7).powi(2), 0.0, 2.0, 1e-12);
        assert!((x - 0.7).abs() < 1e-8, "{x}");
        assert!((fx - 3.0).abs() < 1e-14);
    }
}
