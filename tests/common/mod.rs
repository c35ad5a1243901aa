//! Helpers shared by the integration tests.
#![allow(dead_code)]

use waterbed::analysis::{analyze, AnalysisOptions, AnalysisReport};
use waterbed::design::evaluator::GridEvaluator;
use waterbed::design::schedule::ScheduleBasis;
use waterbed::design::scheduled::ScheduleOutcome;
use waterbed::design::{ControllerReport, DesignReport, Objective, StructureKind, FINAL_INNER_TOL};
use waterbed::job::pi_lead2;
use waterbed::job::DesignJob;
use waterbed::lti::BlockSpec;
use waterbed::lti::{Block, Delay, OpenLoop, TransferFunction};

/// A loop of transfer functions (num, den) and an optional delay (s).
pub fn tf_loop(parts: &[(&[f64], &[f64])], delay: f64) -> OpenLoop {
    let mut blocks: Vec<Block> = parts
        .iter()
        .map(|(n, d)| Block::Tf(TransferFunction::new(n, d).expect("valid test tf")))
        .collect();
    if delay > 0.0 {
        blocks.push(Block::Delay(Delay::new(delay).expect("valid delay")));
    }
    OpenLoop::new(blocks).expect("valid test loop")
}

pub fn report(l: &OpenLoop) -> AnalysisReport {
    analyze(l, &AnalysisOptions::default()).expect("analysis succeeds")
}

pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

pub fn assert_rel(what: &str, got: f64, want: f64, tol: f64) {
    assert!(
        rel(got, want) <= tol,
        "{what}: got {got:.15e}, want {want:.15e} (rel err {:.2e} > {tol:.0e})",
        rel(got, want)
    );
}

/// The brute-force reference of a design job (one plant or several): at
/// each θ of `thetas`, a dense sign × k_p × k_i grid (n × n per sign
/// pattern) evaluated on the design's grid (with several plants, the worst
/// weighted |S| over them), the best candidate stable (with every plant)
/// polished by the CCP with the final verification. The smallest verified
/// M_s bound.
pub fn brute_force(j: &DesignJob, thetas: &[Vec<f64>], n: usize) -> f64 {
    let prob = j.to_problem().expect("problem");
    let mut ev = GridEvaluator::new(&prob);
    let cap = prob.limits.bandwidth_cap;
    let mut best = f64::INFINITY;
    for theta in thetas {
        ev.set_lead(theta);
        let mut cands = Vec::new();
        for sp in [1.0, -1.0] {
            for si in [1.0, -1.0] {
                for a in 0..n {
                    let kp = sp * 10f64.powf(-4.0 + 6.0 * a as f64 / (n - 1) as f64);
                    for b in 0..n {
                        let ki = si
                            * kp.abs()
                            * cap
                            * 10f64.powf(-4.0 + 4.0 * b as f64 / (n - 1) as f64);
                        let e = ev.eval(&[kp, ki]);
                        if e.j.is_finite() && e.cap_excess <= 0.0 {
                            cands.push((e.j, vec![kp, ki]));
                        }
                    }
                }
            }
        }
        cands.sort_by(|a, b| a.0.total_cmp(&b.0));
        if let Some(x) = cands.into_iter().map(|c| c.1).find(|x| ev.is_stable(x)) {
            let signs: Vec<f64> = x.iter().map(|v| v.signum()).collect();
            let v = ev
                .verify(&x, &signs, Objective::MinMs, FINAL_INNER_TOL, 400)
                .expect("polish");
            best = best.min(v.j_true);
        }
    }
    best
}

/// The lead θ grid: log z × log(p/z) over the job's lead box.
pub fn lead_grid(j: &DesignJob, nz: usize, nr: usize) -> Vec<Vec<f64>> {
    let c = j.design.controller;
    let [z0, z1] = c.lead_zero.expect("lead box");
    let r_max = c.lead_ratio_max.unwrap_or(20.0);
    let mut thetas = Vec::new();
    for a in 0..nz {
        let z = z0 * (z1 / z0).powf(a as f64 / (nz - 1) as f64);
        for b in 1..=nr {
            thetas.push(vec![z, z * r_max.powf(b as f64 / nr as f64)]);
        }
    }
    thetas
}

/// The controller rebuilt from the report's numbers, independently of the
/// design module's own polynomials.
pub fn controller_block(r: &DesignReport) -> BlockSpec {
    controller_spec(&r.controller)
}

/// [`controller_block`] of a controller report (an envelope case's).
pub fn controller_spec(c: &ControllerReport) -> BlockSpec {
    match c.structure {
        StructureKind::Pi => BlockSpec::Tf {
            num: vec![c.kp, c.ki],
            den: vec![1.0, 0.0],
        },
        StructureKind::PiLead => {
            let (z, p) = (c.lead_zero.unwrap(), c.lead_pole.unwrap());
            BlockSpec::Zpk {
                zeros: vec![[-c.ki / c.kp, 0.0], [-z, 0.0]],
                poles: vec![[0.0, 0.0], [-p, 0.0]],
                gain: c.kp * p / z,
            }
        }
        StructureKind::PiLead2 => pi_lead2(c.kp, c.ki, c.lead_zero.unwrap(), c.lead_pole.unwrap()),
        StructureKind::Pid => {
            let tf = c.tf.unwrap();
            let kd = c.kd.unwrap();
            BlockSpec::Tf {
                num: vec![c.kp * tf + kd, c.kp + c.ki * tf, c.ki],
                den: vec![tf, 1.0, 0.0],
            }
        }
    }
}

/// The law's gains at scheduling values `sigma` (in the law's variable
/// order), from the reported table alone.
pub fn law_at(s: &ScheduleOutcome, sigma: &[f64]) -> Vec<f64> {
    let n = s.table[0].gains.len();
    let weights: Vec<f64> = match &s.basis {
        ScheduleBasis::Polynomial { .. } => s
            .table
            .iter()
            .map(|e| {
                e.term
                    .iter()
                    .enumerate()
                    .map(|(v, &k)| ((sigma[v] - s.centre[v]) / s.half_range[v]).powi(k as i32))
                    .product()
            })
            .collect(),
        ScheduleBasis::PiecewiseLinear { breakpoints } => s
            .table
            .iter()
            .map(|e| {
                e.term
                    .iter()
                    .enumerate()
                    .map(|(v, &i)| hat(&breakpoints[v], i, sigma[v]))
                    .product()
            })
            .collect(),
    };
    (0..n)
        .map(|g| {
            s.table
                .iter()
                .zip(&weights)
                .map(|(e, w)| w * e.gains[g])
                .sum()
        })
        .collect()
}

/// The i-th hat function of breakpoints `b` at v, held constant beyond the
/// ends (what a table lookup with clamping does).
pub fn hat(b: &[f64], i: usize, v: f64) -> f64 {
    let v = v.clamp(b[0], b[b.len() - 1]);
    let left = if i > 0 { b[i - 1] } else { f64::NEG_INFINITY };
    let right = b.get(i + 1).copied().unwrap_or(f64::INFINITY);
    if v == b[i] {
        1.0
    } else if v > left && v < b[i] {
        (v - left) / (b[i] - left)
    } else if v > b[i] && v < right {
        (right - v) / (right - b[i])
    } else {
        0.0
    }
}

/// A random discrete loop: k·Π(z − zᵢ)/Π(z − pᵢ) with real and complex
/// roots inside and outside the unit circle, and optional delay samples.
pub fn random_discrete_tf(
) -> impl proptest::strategy::Strategy<Value = (Vec<f64>, Vec<f64>, usize, f64)> {
    use proptest::strategy::Strategy as _;
    (
        proptest::collection::vec((0.05f64..1.6, 0.0f64..3.1), 1..5),
        proptest::collection::vec((0.05f64..1.3, 0.0f64..3.1), 0..3),
        0usize..3,
        0.01f64..3.0,
    )
        .prop_map(|(poles, zeros, delay, k)| {
            let poly = |roots: &[(f64, f64)]| {
                let mut c = vec![1.0];
                for &(r, a) in roots {
                    let factor: Vec<f64> = if a < 0.3 {
                        vec![1.0, -r]
                    } else {
                        vec![1.0, -2.0 * r * a.cos(), r * r]
                    };
                    let mut next = vec![0.0; c.len() + factor.len() - 1];
                    for (i, x) in c.iter().enumerate() {
                        for (j, y) in factor.iter().enumerate() {
                            next[i + j] += x * y;
                        }
                    }
                    c = next;
                }
                c
            };
            let den = poly(&poles);
            let num: Vec<f64> = poly(&zeros).iter().map(|x| x * k).collect();
            (num, den, delay, k)
        })
}
