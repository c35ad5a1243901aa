//! Dolan–Moré performance profile of the optimizer benchmark
//! (`waterbed bench-optimizers --plot DIR`): for each outer method s the
//! share ρ_s(τ) of problems it brought within 0.1 % of the best known M in
//! at most τ times the fastest method's time, as a step curve over a log τ
//! axis. ρ_s(1) is the share of wins, the curve's right end the share
//! solved.

use super::common::{render, Axis, Figure, Mark, Panel, Series, Styles};
use crate::error::{Error, Result};
use crate::job::PerformanceProfile;

/// File stem of the figure (`performance_profile.svg`).
pub const PROFILE_FIGURE: &str = "performance_profile";

/// The step curve of `rho` over `tau`, held to `x_end`: ρ jumps at each τ.
fn steps(tau: &[f64], rho: &[f64], x_end: f64) -> Vec<(f64, f64)> {
    let mut pts = Vec::with_capacity(2 * tau.len() + 1);
    let mut prev: Option<f64> = None;
    for (&t, &r) in tau.iter().zip(rho) {
        if let Some(p) = prev {
            pts.push((t, p));
        }
        pts.push((t, r));
        prev = Some(r);
    }
    if let Some(p) = prev {
        pts.push((x_end, p));
    }
    pts
}

/// The profile's curves, one per method, over τ ∈ [1, 1.25·max ratio] on a
/// log axis (ρ in [0, 1]). Errors name `profile.tau` (empty, not
/// increasing from 1) and `profile.curves[i].rho` (length or range).
pub fn profile_figure(profile: &PerformanceProfile) -> Result<Figure> {
    let tau = &profile.tau;
    if tau.is_empty()
        || tau[0] != 1.0
        || tau
            .windows(2)
            .any(|w| w[0].partial_cmp(&w[1]) != Some(std::cmp::Ordering::Less))
    {
        return Err(Error::invalid(
            "profile.tau",
            "must be a non-empty increasing grid starting at 1",
        ));
    }
    for (i, c) in profile.curves.iter().enumerate() {
        if c.rho.len() != tau.len() || c.rho.iter().any(|r| !(0.0..=1.0).contains(r)) {
            return Err(Error::invalid(
                format!("profile.curves[{i}].rho"),
                "needs one share in [0, 1] per τ",
            ));
        }
    }
    let last = tau.last().copied().unwrap_or(1.0).max(profile.max_ratio);
    let x_end = if last > 1.0 { 1.25 * last } else { 2.0 };
    let mut st = Styles::default();
    let mut series = Vec::new();
    let marks = [Mark::Circle, Mark::Square, Mark::Triangle, Mark::Diamond];
    for (k, c) in profile.curves.iter().enumerate() {
        let line = st.data();
        let label = format!(
            "{}: wins {:.0} %, solves {:.0} %",
            c.method,
            100.0 * c.wins,
            100.0 * c.solved
        );
        let dots = st.fixed((line.colour.0, line.colour.1, line.colour.2), None, 1);
        series.push(Series::line(label, steps(tau, &c.rho, x_end), line));
        series.push(Series::markers(
            format!("{}: ρ(1), the share of wins", c.method),
            vec![(1.0, c.wins)],
            dots,
            marks[k % marks.len()],
            4,
        ));
    }
    let warnings = if profile.problems == 0 {
        vec!["no problems: the profile is empty".to_string()]
    } else {
        Vec::new()
    };
    render(
        PROFILE_FIGURE,
        &format!(
            "Performance profile of the outer searches ({} problems, target 0.1 % of best known)",
            profile.problems
        ),
        vec![Panel {
            caption: None,
            x: Axis::log(
                "τ: time to target over the fastest method's (ratio, log scale)",
                [1.0, x_end],
            ),
            y: Axis::linear(
                "ρ(τ): share of problems within τ of the fastest",
                [0.0, 1.05],
            ),
            series,
            notes: Vec::new(),
            equal_aspect: false,
        }],
        1,
        1,
        warnings,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::job::ProfileCurve;

    #[test]
    fn steps_hold_each_share_until_the_next_tau() {
        let s = steps(&[1.0, 2.0, 4.0], &[0.5, 0.5, 1.0], 5.0);
        assert_eq!(
            s,
            vec![
                (1.0, 0.5),
                (2.0, 0.5),
                (2.0, 0.5),
                (4.0, 0.5),
                (4.0, 1.0),
                (5.0, 1.0)
            ]
        );
    }

    #[test]
    fn draws_one_curve_per_method_and_refuses_bad_grids() {
        let curve = |m: &str, rho: Vec<f64>| ProfileCurve {
            method: m.into(),
            wins: rho[0],
            solved: rho[rho.len() - 1],
            rho,
        };
        let mut p = PerformanceProfile {
            tau: vec![1.0, 1.5, 3.0],
            curves: vec![
                curve("a", vec![0.5, 1.0, 1.0]),
                curve("b", vec![0.5, 0.5, 0.5]),
            ],
            max_ratio: 3.0,
            problems: 2,
        };
        let f = profile_figure(&p).expect("figure");
        assert_eq!(f.name, PROFILE_FIGURE);
        assert!(f.svg.starts_with("<svg"));
        p.tau = vec![2.0, 3.0, 4.0];
        assert!(profile_figure(&p).is_err());
    }
}
