//! The real-axis parity test: a necessary condition for closed-loop
//! stability that costs one product per plant, used to discard start
//! candidates before the grid's encirclement count.
//!
//! With a plant P = N(s)/D(s)·e^{−sτ} and a controller with integral
//! action, C = (k_p s + k_i)·N_c(s)/(s·D_c(s)) (`pi`, `pi_lead`, `pid`; the
//! lead's D_c monic with poles at −p < 0, so N_c(0) > 0), the closed loop's
//! characteristic function Δ(s) = s·D·D_c + (k_p s + k_i)·N·N_c·e^{−sτ} is
//! real on the real axis, with Δ(0) = k_i·N_c(0)·N(0) and, for a strictly
//! proper plant (relative degree ≥ 2 for `pid`, whose derivative term
//! raises the controller's degree), Δ(σ) of the sign of D's leading
//! coefficient as σ → +∞ (the delay only shrinks the second term there).
//! Opposite signs put a root of Δ in (0, ∞) by the intermediate value
//! theorem: the loop is unstable whatever its Nyquist plot looks like on a
//! grid. This is the Routh necessary condition in its delay-tolerant form.
//!
//! For `tf` and `zpk` blocks the signs are exact: the constant and leading
//! coefficients of a product of polynomials are products of theirs. With a
//! state-space block (whose polynomials are computed) the sign comes from
//! sign N(0)·sign lead(D) = sign P(0)·(−1)^r, r the number of real poles in
//! the right half-plane (a pair counted as complex or as two real poles
//! gives the same parity), and only where P(0) and every real pole are
//! clear of zero (1e-6 of the plant's largest |P(jω)| on the design grid,
//! 1e-9 of its largest pole). A plant with N(0) = 0 (a washout) or a pole
//! at the origin gets no verdict.

use super::ccp::Workspace;
use super::structure::Structure;
use crate::lti::{Block, OpenLoop};

/// Per plant, sign(N(0))·sign(lead(D)) where the test applies: a k_i of
/// the other sign leaves that plant's loop unstable.
pub(crate) struct RealAxisParity {
    signs: Vec<Option<f64>>,
}

impl RealAxisParity {
    /// The test for every plant of `ws`'s problem.
    pub(crate) fn of(ws: &Workspace) -> Self {
        let p = ws.problem;
        let signs = p
            .plants()
            .zip(ws.segments())
            .map(|(l, range)| {
                let peak = ws.p[range].iter().map(|v| v.norm()).fold(0.0, f64::max);
                plant_sign(&p.structure, l, peak)
            })
            .collect();
        RealAxisParity { signs }
    }

    /// Whether the gains (variables `x` of `ws`) may stabilise every plant:
    /// false only where the test proves a loop unstable.
    pub(crate) fn allows(&self, ws: &Workspace, x: &[f64]) -> bool {
        self.signs
            .iter()
            .enumerate()
            .all(|(plant, sign)| match sign {
                Some(sign) => {
                    let ki = ws.gains_of(plant, x).get(1).copied().unwrap_or(0.0);
                    ki * sign >= 0.0
                }
                None => true,
            })
    }
}

/// sign(N(0))·sign(lead(D)) of `plant` under `structure` (`peak` its
/// largest |P(jω)| on the design grid), `None` where the test does not
/// apply.
fn plant_sign(structure: &Structure, plant: &OpenLoop, peak: f64) -> Option<f64> {
    let needed = match structure {
        Structure::Pid { .. } => 2,
        Structure::Pi | Structure::PiLead { .. } => 1,
    };
    if plant.relative_degree() < needed {
        return None;
    }
    let clear = |v: f64| v != 0.0 && v.is_finite();
    if plant.blocks().iter().all(|b| !matches!(b, Block::Ss(_))) {
        let n0 = plant.num().coeffs().last().copied()?;
        let lead = plant.den().leading();
        return (clear(n0) && clear(lead)).then(|| n0.signum() * lead.signum());
    }
    let poles = plant.poles();
    let biggest = poles.iter().map(|p| p.norm()).fold(0.0, f64::max);
    let real = |p: &&num_complex::Complex64| p.im.abs() <= 1e-9 * p.norm();
    if poles
        .iter()
        .filter(real)
        .any(|p| p.norm() <= 1e-9 * biggest)
    {
        return None;
    }
    let rhp = poles.iter().filter(real).filter(|p| p.re > 0.0).count();
    let p0 = plant.response(0.0);
    let p0_clear = clear(p0.re) && p0.re.abs() >= 1e-6 * peak && p0.im.abs() <= 1e-9 * p0.re.abs();
    p0_clear.then(|| p0.re.signum() * if rhp % 2 == 0 { 1.0 } else { -1.0 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::{analyze, AnalysisOptions};
    use crate::lti::{BlockSpec, LoopSpec, OutputSpec, ShortPeriodSpec};

    fn tf(num: &[f64], den: &[f64]) -> BlockSpec {
        BlockSpec::Tf {
            num: num.to_vec(),
            den: den.to_vec(),
        }
    }

    fn plant(blocks: &[BlockSpec]) -> OpenLoop {
        LoopSpec {
            blocks: blocks.to_vec(),
        }
        .to_open_loop("plant")
        .expect("valid plant")
    }

    /// 1/(s − a) under PI: Δ = s² + (k·k_p − a)s + k·k_i, so Routh asks
    /// k·k_i > 0, the sign the test returns; a delay changes nothing; a
    /// zero at the origin and a biproper plant get no verdict.
    #[test]
    fn the_sign_of_ki_follows_routh() {
        let pi = Structure::Pi;
        let unstable = |k: f64| plant(&[tf(&[k], &[1.0, -2.0])]);
        assert_eq!(plant_sign(&pi, &unstable(3.0), 1.0), Some(1.0));
        assert_eq!(plant_sign(&pi, &unstable(-3.0), 1.0), Some(-1.0));
        let delayed = plant(&[tf(&[3.0], &[1.0, -2.0]), BlockSpec::Delay(0.1)]);
        assert_eq!(plant_sign(&pi, &delayed, 1.0), Some(1.0));
        let washout = plant(&[tf(&[1.0, 0.0], &[1.0, 3.0, 2.0])]);
        assert_eq!(plant_sign(&pi, &washout, 1.0), None);
        let biproper = plant(&[tf(&[1.0, 1.0], &[1.0, -2.0])]);
        assert_eq!(plant_sign(&pi, &biproper, 1.0), None);
        let pid = Structure::Pid { tf: 0.01 };
        assert_eq!(plant_sign(&pid, &unstable(3.0), 1.0), None);
    }

    /// Every PI and second-order-lead loop the test rejects is unstable by
    /// the core's exact Nyquist check, on unstable plants with delays, a
    /// right-half-plane zero and a negative gain; the gains it allows
    /// include stable loops (the test is not vacuous).
    #[test]
    fn rejected_gains_are_unstable_by_the_exact_check() {
        let plants = [
            vec![tf(&[3.0], &[1.0, -2.0]), BlockSpec::Delay(0.05)],
            vec![tf(&[-1.0, 6.0], &[1.0, 3.0, -10.0])],
            vec![tf(&[-4.0], &[1.0, 1.0, -6.0]), tf(&[20.0], &[1.0, 20.0])],
            // An unstable short period (a state-space block: the sign
            // comes from P(0) and the right-half-plane poles).
            vec![
                tf(&[20.0], &[1.0, 20.0]),
                BlockSpec::ShortPeriod(ShortPeriodSpec {
                    z_alpha: -0.9,
                    z_q: 0.0,
                    m_alpha: 12.0,
                    m_q: -1.4,
                    z_delta: -0.1,
                    m_delta: 20.0,
                    output: OutputSpec::Q,
                }),
                BlockSpec::Delay(0.02),
            ],
        ];
        let mut state = 0x2545f4914f6cdd1du64;
        let mut uniform = |lo: f64, hi: f64| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            lo + (hi - lo) * (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for blocks in &plants {
            let l = plant(blocks);
            let structure = Structure::PiLead {
                order: 2,
                z_min: 0.5,
                z_max: 30.0,
                r_max: 20.0,
            };
            let sign = plant_sign(&structure, &l, 1.0).expect("verdict");
            let (mut rejected, mut stable_allowed) = (0, 0);
            for _ in 0..120 {
                let x = [uniform(-4.0, 4.0), uniform(-4.0, 4.0)];
                let z = uniform(0.5, 10.0);
                let theta = [z, z * uniform(1.05, 2.0)];
                let c = structure.to_block(&x, &theta).expect("controller");
                let mut all = vec![c];
                all.extend(l.blocks().iter().cloned());
                let cl = OpenLoop::new(all).expect("loop");
                let a = analyze(&cl, &AnalysisOptions::default()).expect("analysis");
                if x[1] * sign < 0.0 {
                    rejected += 1;
                    assert!(!a.closed_loop_stable, "{blocks:?} x {x:?} θ {theta:?}");
                } else if a.closed_loop_stable {
                    stable_allowed += 1;
                }
            }
            assert!(
                rejected > 20 && stable_allowed > 0,
                "{blocks:?}: {rejected} rejected, {stable_allowed} allowed and stable"
            );
        }
    }
}
