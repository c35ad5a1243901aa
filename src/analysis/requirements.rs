//! Clearance requirements (issue 14, part 2): the margins a flight-control
//! clearance report signs off — by default gain margin ±6 dB and phase
//! margin 45° (MIL-F-9490D, MIL-DTL-9490E practice) — checked pass or fail
//! with the margin that decides each, beside the certificates that imply
//! them: the region Eq. 7 guarantees from M_s alone, and the balanced disk.
//!
//! The clearance itself is the loop's own margins: closed-loop stability,
//! the nearest gain margin on each side, the smallest phase margin and,
//! when a bound is given, M_s. The `eq7_…` and `disk_…` entries say whether
//! M_s alone, or the disk of simultaneous gain and phase variation, already
//! guarantees the same margins; they are reported, not required.

use serde::{Deserialize, Serialize};

use super::{guaranteed_margins, AnalysisReport, DiskMargin, MarginSide};
use crate::error::{Error, Result};

/// The usual flight-control gain margin requirement, ± dB.
pub const DEFAULT_GAIN_MARGIN_DB: f64 = 6.0;
/// The usual flight-control phase margin requirement, degrees.
pub const DEFAULT_PHASE_MARGIN_DEG: f64 = 45.0;

/// The `requirements` section of a job. Every field has its default.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Requirements {
    /// Gain margin required on each side, dB (> 0): upper ≥ +g, lower ≤ −g.
    #[serde(default = "default_gain_margin")]
    pub gain_margin_db: f64,
    /// Phase margin required, degrees (0 to 180).
    #[serde(default = "default_phase_margin")]
    pub phase_margin_deg: f64,
    /// Optional bound M_s ≤ ms_max (≥ 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ms_max: Option<f64>,
}

fn default_gain_margin() -> f64 {
    DEFAULT_GAIN_MARGIN_DB
}

fn default_phase_margin() -> f64 {
    DEFAULT_PHASE_MARGIN_DEG
}

impl Default for Requirements {
    fn default() -> Self {
        Requirements {
            gain_margin_db: DEFAULT_GAIN_MARGIN_DB,
            phase_margin_deg: DEFAULT_PHASE_MARGIN_DEG,
            ms_max: None,
        }
    }
}

impl Requirements {
    /// Errors name `requirements.<field>`.
    pub fn validate(&self) -> Result<()> {
        let g = self.gain_margin_db;
        if !(g.is_finite() && g > 0.0) {
            return Err(Error::invalid(
                "requirements.gain_margin_db",
                format!("is {g}; give a positive number of dB (each side)"),
            ));
        }
        let p = self.phase_margin_deg;
        if !(p.is_finite() && p > 0.0 && p <= 180.0) {
            return Err(Error::invalid(
                "requirements.phase_margin_deg",
                format!("is {p}; give degrees in (0, 180]"),
            ));
        }
        if let Some(m) = self.ms_max {
            if !(m.is_finite() && m >= 1.0) {
                return Err(Error::invalid(
                    "requirements.ms_max",
                    format!("is {m}; M_s is at least 1 for any loop with |L(∞)| small"),
                ));
            }
        }
        Ok(())
    }
}

/// One requirement checked.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RequirementResult {
    /// What is required (`closed_loop_stable`, `gain_margin_upper_db`,
    /// `gain_margin_lower_db`, `phase_margin_deg`, `ms`, and the
    /// certificates `eq7_gain_margin_db`, `eq7_phase_margin_deg`,
    /// `disk_gain_margin_db`, `disk_phase_margin_deg`).
    pub name: &'static str,
    /// Whether it is met.
    pub pass: bool,
    /// The loop's value (±∞ where the loop has no such crossing).
    pub value: f64,
    /// The limit it is compared with.
    pub limit: f64,
}

/// The margins a requirement check reads, from an analysis or an envelope
/// case.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopMargins {
    /// Closed-loop stability.
    pub stable: bool,
    /// The nearest upper gain margin, dB (`None`: no phase crossover above).
    pub gain_margin_upper_db: Option<f64>,
    /// The nearest lower gain margin, dB (`None`: none below).
    pub gain_margin_lower_db: Option<f64>,
    /// The smallest |phase margin|, degrees (`None`: no gain crossover).
    pub phase_margin_deg: Option<f64>,
    /// M_s.
    pub ms: f64,
    /// The balanced disk margin, if computed.
    pub disk: Option<DiskMargin>,
}

impl LoopMargins {
    /// The margins of an analysis: the nearest gain margin on each side,
    /// the phase margin of smallest magnitude, M_s and the balanced disk.
    pub fn of_analysis(a: &AnalysisReport) -> Self {
        let side = |s: MarginSide| {
            a.gain_margins
                .iter()
                .filter(move |g| g.side == s)
                .map(|g| g.db)
        };
        LoopMargins {
            stable: a.closed_loop_stable,
            gain_margin_upper_db: side(MarginSide::Upper).reduce(f64::min),
            gain_margin_lower_db: side(MarginSide::Lower).reduce(f64::max),
            phase_margin_deg: a.phase_margins.iter().map(|p| p.deg).reduce(|x, y| {
                if y.abs() < x.abs() {
                    y
                } else {
                    x
                }
            }),
            ms: a.ms,
            disk: a.disk_margins.iter().find(|d| d.skew == 0.0).copied(),
        }
    }
}

/// Every requirement of `req` checked on `m`, in a fixed order.
pub fn check_requirements(req: &Requirements, m: &LoopMargins) -> Vec<RequirementResult> {
    let (g, p) = (req.gain_margin_db, req.phase_margin_deg);
    let entry = |name, pass, value, limit| RequirementResult {
        name,
        pass,
        value,
        limit,
    };
    let up = m.gain_margin_upper_db.unwrap_or(f64::INFINITY);
    let low = m.gain_margin_lower_db.unwrap_or(f64::NEG_INFINITY);
    let pm = m.phase_margin_deg.map_or(f64::INFINITY, f64::abs);
    let stable = m.stable && m.ms.is_finite();
    let mut out = vec![
        entry(
            "closed_loop_stable",
            stable,
            f64::from(u8::from(stable)),
            1.0,
        ),
        entry("gain_margin_upper_db", stable && up >= g, up, g),
        entry("gain_margin_lower_db", stable && low <= -g, low, -g),
        entry("phase_margin_deg", stable && pm >= p, pm, p),
    ];
    if let Some(limit) = req.ms_max {
        out.push(entry("ms", stable && m.ms <= limit, m.ms, limit));
    }
    // Eq. 7: the margins M_s guarantees; the binding side of the gain.
    let eq7 = guaranteed_margins(m.ms);
    let eq7_gain = eq7
        .gain_margin_upper_db
        .unwrap_or(f64::INFINITY)
        .min(-eq7.gain_margin_lower_db);
    out.push(entry(
        "eq7_gain_margin_db",
        stable && eq7_gain >= g,
        eq7_gain,
        g,
    ));
    out.push(entry(
        "eq7_phase_margin_deg",
        stable && eq7.phase_margin_deg >= p,
        eq7.phase_margin_deg,
        p,
    ));
    if let Some(d) = m.disk {
        let [lo, hi] = d.gain_margin_db;
        let gain = hi.min(-lo);
        out.push(entry("disk_gain_margin_db", stable && gain >= g, gain, g));
        out.push(entry(
            "disk_phase_margin_deg",
            stable && d.phase_margin_deg >= p,
            d.phase_margin_deg,
            p,
        ));
    }
    out
}

/// Whether the clearance requirements (stability, gain and phase margins,
/// M_s) all pass; the certificates do not count.
pub fn clears(results: &[RequirementResult]) -> bool {
    results
        .iter()
        .filter(|r| !r.name.starts_with("eq7_") && !r.name.starts_with("disk_"))
        .all(|r| r.pass)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn margins(up: f64, low: f64, pm: f64, ms: f64) -> LoopMargins {
        LoopMargins {
            stable: true,
            gain_margin_upper_db: Some(up),
            gain_margin_lower_db: Some(low),
            phase_margin_deg: Some(pm),
            ms,
            disk: None,
        }
    }

    #[test]
    fn each_margin_decides_its_requirement() {
        let req = Requirements::default();
        let r = check_requirements(&req, &margins(9.1, -8.3, 49.9, 1.6));
        assert!(clears(&r), "{r:?}");
        let by = |r: &[RequirementResult], n: &str| r.iter().find(|x| x.name == n).cloned();
        assert_eq!(by(&r, "gain_margin_lower_db").map(|x| x.limit), Some(-6.0));
        // M_s = 1.6 guarantees only 8.5 / −4.2 dB and 36.4°: Eq. 7 alone
        // does not certify ±6 dB, 45°.
        assert_eq!(by(&r, "eq7_gain_margin_db").map(|x| x.pass), Some(false));
        assert_eq!(by(&r, "eq7_phase_margin_deg").map(|x| x.pass), Some(false));
        let r = check_requirements(&req, &margins(9.1, -5.0, 49.9, 1.6));
        assert!(!clears(&r));
        assert_eq!(
            by(&r, "gain_margin_lower_db").map(|x| (x.pass, x.value)),
            Some((false, -5.0))
        );
        let r = check_requirements(&req, &margins(9.1, -8.3, -40.0, 1.6));
        assert_eq!(
            by(&r, "phase_margin_deg").map(|x| (x.pass, x.value)),
            Some((false, 40.0))
        );
        // No crossing on a side: unbounded there, and met.
        let mut m = margins(9.1, -8.3, 49.9, 1.1);
        m.gain_margin_upper_db = None;
        let r = check_requirements(
            &Requirements {
                ms_max: Some(1.2),
                ..req
            },
            &m,
        );
        assert!(clears(&r));
        assert_eq!(
            by(&r, "gain_margin_upper_db").map(|x| x.value),
            Some(f64::INFINITY)
        );
        // M_s = 1.1 guarantees 20.8 / −5.6 dB, 54°: the lower side binds.
        assert_eq!(by(&r, "eq7_phase_margin_deg").map(|x| x.pass), Some(true));
        assert_eq!(by(&r, "eq7_gain_margin_db").map(|x| x.pass), Some(false));
        // An unstable loop passes nothing.
        m.stable = false;
        let r = check_requirements(&req, &m);
        assert!(r.iter().all(|x| !x.pass), "{r:?}");
    }

    #[test]
    fn bad_requirements_name_the_field() {
        let bad = Requirements {
            gain_margin_db: -1.0,
            ..Default::default()
        };
        assert_eq!(
            bad.validate().expect_err("negative").field(),
            Some("requirements.gain_margin_db")
        );
        let bad = Requirements {
            phase_margin_deg: 270.0,
            ..Default::default()
        };
        assert_eq!(
            bad.validate().expect_err("too big").field(),
            Some("requirements.phase_margin_deg")
        );
        let bad = Requirements {
            ms_max: Some(0.5),
            ..Default::default()
        };
        assert_eq!(
            bad.validate().expect_err("below 1").field(),
            Some("requirements.ms_max")
        );
        Requirements::default().validate().expect("defaults");
    }
}
