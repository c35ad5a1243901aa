//! Controller structures and their basis responses.
//!
//! Every structure is linear in its gains x = (k_p, k_i[, k_d]):
//! C(jω; x, θ) = Σ x_i·b_i(jω; θ), so L(jω) = Σ x_i·B_i(jω; θ) with
//! B_i = b_i·P. The nonlinear parameters θ (lead zero z and pole p, rad/s)
//! are searched by the outer optimizer; the gains by the convex inner one.

use num_complex::Complex64;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::lti::{Block, Poly, TransferFunction, Zpk};

/// The controller structure and the bounds of its nonlinear parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Structure {
    /// C = k_p + k_i/s.
    Pi,
    /// C = (k_p + k_i/s)·[(s/z + 1)/(s/p + 1)]^order, order 1 (`pi_lead`) or
    /// 2 (`pi_lead2`), z ∈ [z_min, z_max] rad/s, 1 < p/z ≤ r_max.
    PiLead {
        /// Number of lead stages in series: 1 or 2.
        order: u32,
        /// Lowest lead zero z, rad/s.
        z_min: f64,
        /// Highest lead zero z, rad/s.
        z_max: f64,
        /// Largest lead ratio p/z (> 1).
        r_max: f64,
    },
    /// C = k_p + k_i/s + k_d·s/(T_f s + 1), T_f > 0 given (s).
    Pid {
        /// Derivative filter time constant T_f, s.
        tf: f64,
    },
}

/// The structure's name as in the JSON contract.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StructureKind {
    /// PI (`pi`).
    #[serde(alias = "STRUCTURE_PI")]
    Pi,
    /// PI with one lead stage (`pi_lead`).
    #[serde(alias = "STRUCTURE_PI_LEAD")]
    PiLead,
    /// PI with two identical lead stages (`pi_lead2`).
    #[serde(alias = "STRUCTURE_PI_LEAD2")]
    PiLead2,
    /// PID with a filtered derivative (`pid`).
    #[serde(alias = "STRUCTURE_PID")]
    Pid,
}

impl Structure {
    /// The structure's kind, without its parameters.
    pub fn kind(&self) -> StructureKind {
        match self {
            Structure::Pi => StructureKind::Pi,
            Structure::PiLead { order: 1, .. } => StructureKind::PiLead,
            Structure::PiLead { .. } => StructureKind::PiLead2,
            Structure::Pid { .. } => StructureKind::Pid,
        }
    }

    /// Name used in messages (`pi`, `pi_lead`, `pi_lead2`, `pid`).
    pub fn name(&self) -> &'static str {
        match self.kind() {
            StructureKind::Pi => "pi",
            StructureKind::PiLead => "pi_lead",
            StructureKind::PiLead2 => "pi_lead2",
            StructureKind::Pid => "pid",
        }
    }

    /// Number of gains (2 or 3).
    pub fn n_gains(&self) -> usize {
        match self {
            Structure::Pid { .. } => 3,
            _ => 2,
        }
    }

    /// Number of nonlinear parameters θ (0 or 2).
    pub fn n_theta(&self) -> usize {
        match self {
            Structure::PiLead { .. } => 2,
            _ => 0,
        }
    }

    /// Checks the bounds; `field` is the JSON path of the controller.
    pub fn validate(&self, field: &str) -> Result<()> {
        match *self {
            Structure::Pi => Ok(()),
            Structure::Pid { tf } => {
                if tf.is_finite() && tf > 0.0 {
                    Ok(())
                } else {
                    Err(Error::invalid(
                        format!("{field}.tf"),
                        format!("is {tf}; the derivative filter time constant T_f must be a positive time in seconds"),
                    ))
                }
            }
            Structure::PiLead {
                z_min,
                z_max,
                r_max,
                ..
            } => {
                if !(z_min.is_finite() && z_max.is_finite() && z_min > 0.0) {
                    return Err(Error::invalid(
                        format!("{field}.lead_zero"),
                        format!("is [{z_min}, {z_max}]; the lead-zero bounds must be positive finite frequencies in rad/s"),
                    ));
                }
                if z_min > z_max {
                    return Err(Error::invalid(
                        format!("{field}.lead_zero"),
                        format!("is [{z_min}, {z_max}]: the lower bound exceeds the upper one, the lead-zero range is empty"),
                    ));
                }
                if !(r_max.is_finite() && r_max > 1.0) {
                    return Err(Error::invalid(
                        format!("{field}.lead_ratio_max"),
                        format!("is {r_max}; a lead needs p/z > 1, so the ratio bound must exceed 1 (the range 1 < p/z ≤ r_max is empty)"),
                    ));
                }
                Ok(())
            }
        }
    }

    /// Controller basis b_i(jω; θ) at ω rad/s: C(jω) = Σ x_i b_i. θ = (z, p)
    /// for the leads (ignored otherwise).
    pub(crate) fn basis(&self, w: f64, theta: &[f64], out: &mut [Complex64; 3]) {
        let s = Complex64::new(0.0, w);
        let inv_s = Complex64::new(0.0, -1.0 / w);
        match *self {
            Structure::Pi => {
                out[0] = Complex64::new(1.0, 0.0);
                out[1] = inv_s;
                out[2] = Complex64::new(0.0, 0.0);
            }
            Structure::PiLead { order, .. } => {
                // Without θ (a workspace not yet set) the lead is left out.
                let lead = match theta {
                    [z, p, ..] => (s / *z + 1.0) / (s / *p + 1.0),
                    _ => Complex64::new(1.0, 0.0),
                };
                let f = if order == 1 { lead } else { lead * lead };
                out[0] = f;
                out[1] = f * inv_s;
                out[2] = Complex64::new(0.0, 0.0);
            }
            Structure::Pid { tf } => {
                out[0] = Complex64::new(1.0, 0.0);
                out[1] = inv_s;
                out[2] = s / (s * tf + 1.0);
            }
        }
    }

    /// The controller as a transfer-function block (for the stability check
    /// and the final analysis). `x` = (k_p, k_i[, k_d]).
    pub fn to_block(&self, x: &[f64], theta: &[f64]) -> Result<Block> {
        if let Some(zpk) = self.closed_form_zpk(x, theta)? {
            return Ok(Block::Zpk(zpk));
        }
        let (num, den) = self.polynomials(x, theta);
        Ok(Block::Tf(TransferFunction::new(
            num.coeffs(),
            den.coeffs(),
        )?))
    }

    /// The controller's zeros, poles and gain in closed form, sparing the
    /// stability check a polynomial root finding: PI and PI + lead with
    /// k_p, k_i ≠ 0 and a lead pole apart from its zero,
    /// C(s) = k_p (p/z)^order (s + k_i/k_p)(s + z)^order / (s (s + p)^order).
    /// `None` for the other cases (the transfer-function path).
    fn closed_form_zpk(&self, x: &[f64], theta: &[f64]) -> Result<Option<Zpk>> {
        let (kp, ki) = (x[0], x.get(1).copied().unwrap_or(0.0));
        if !(kp != 0.0 && ki != 0.0 && kp.is_finite() && ki.is_finite()) {
            return Ok(None);
        }
        let pi_zero = [-ki / kp, 0.0];
        let origin = [0.0, 0.0];
        match *self {
            Structure::Pi => Zpk::new(&[pi_zero], &[origin], kp).map(Some),
            Structure::PiLead { order, .. } => {
                let [z, p, ..] = *theta else {
                    return Ok(None);
                };
                let apart = (p - z).abs() > 1e-9 * p.abs().max(z.abs());
                if !(z.is_finite() && p.is_finite() && z > 0.0 && p > 0.0 && apart) {
                    return Ok(None);
                }
                let mut zeros = vec![pi_zero];
                let mut poles = vec![origin];
                for _ in 0..order {
                    zeros.push([-z, 0.0]);
                    poles.push([-p, 0.0]);
                }
                let gain = kp * (p / z).powi(order as i32);
                if !gain.is_finite() {
                    return Ok(None);
                }
                Zpk::new(&zeros, &poles, gain).map(Some)
            }
            Structure::Pid { .. } => Ok(None),
        }
    }

    /// Numerator and denominator of C(s), descending.
    pub fn polynomials(&self, x: &[f64], theta: &[f64]) -> (Poly, Poly) {
        let kd = x.get(2).copied().unwrap_or(0.0);
        match *self {
            Structure::Pi => (Poly::new(&[x[0], x[1]]), Poly::new(&[1.0, 0.0])),
            Structure::PiLead { order, .. } => {
                let (z, p) = match theta {
                    [z, p, ..] => (*z, *p),
                    _ => (f64::INFINITY, f64::INFINITY),
                };
                let ln = Poly::new(&[1.0 / z, 1.0]);
                let ld = Poly::new(&[1.0 / p, 1.0]);
                let mut num = Poly::new(&[x[0], x[1]]);
                let mut den = Poly::new(&[1.0, 0.0]);
                for _ in 0..order {
                    num = num.mul(&ln);
                    den = den.mul(&ld);
                }
                (num, den)
            }
            Structure::Pid { tf } => {
                // [k_p s (T_f s + 1) + k_i (T_f s + 1) + k_d s²] / [s (T_f s + 1)]
                let num = Poly::new(&[x[0] * tf + kd, x[0] + x[1] * tf, x[1]]);
                let den = Poly::new(&[tf, 1.0, 0.0]);
                (num, den)
            }
        }
    }

    /// θ from the outer search coordinates (log z, log(p/z)).
    pub(crate) fn theta_from_log(&self, y: &[f64]) -> Vec<f64> {
        match (self, y) {
            (Structure::PiLead { .. }, [log_z, log_r, ..]) => {
                let z = log_z.exp();
                vec![z, z * log_r.exp()]
            }
            _ => Vec::new(),
        }
    }

    /// The box of the outer coordinates: ([ln z_min, ln z_max], (0, ln r_max]).
    pub(crate) fn log_box(&self) -> Vec<(f64, f64)> {
        match *self {
            Structure::PiLead {
                z_min,
                z_max,
                r_max,
                ..
            } => vec![(z_min.ln(), z_max.ln()), (0.0, r_max.ln())],
            _ => Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn basis_matches_polynomials() {
        let structures = [
            Structure::Pi,
            Structure::PiLead {
                order: 1,
                z_min: 1.0,
                z_max: 10.0,
                r_max: 10.0,
            },
            Structure::PiLead {
                order: 2,
                z_min: 1.0,
                z_max: 10.0,
                r_max: 10.0,
            },
            Structure::Pid { tf: 0.01 },
        ];
        let x = [0.7, 1.3, 0.05];
        let theta = [3.0, 17.0];
        for st in structures {
            let (n, d) = st.polynomials(&x, &theta);
            for w in [0.1, 1.0, 7.0, 100.0] {
                let mut b = [Complex64::new(0.0, 0.0); 3];
                st.basis(w, &theta, &mut b);
                let c: Complex64 = (0..st.n_gains()).map(|i| b[i] * x[i]).sum();
                let s = Complex64::new(0.0, w);
                let c2 = n.eval(s) / d.eval(s);
                assert!((c - c2).norm() < 1e-12 * c2.norm().max(1.0), "{st:?} {w}");
            }
        }
    }
}
