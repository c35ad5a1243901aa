//! A scheduled law's lead fixed per region of the scheduling space (issue
//! 13): flight-control laws often switch their compensation between
//! regimes (subsonic, transonic, supersonic) while the gains follow a
//! table within each.
//!
//! The regions are the cells of interior boundaries on some of the
//! scheduling variables; a case belongs to the cell its values fall in
//! (a value on a boundary to the cell above it). Each region's lead is the
//! lead of the same family of law designed over that region's cases alone
//! ([`GainSchedule::restricted_to`]); then the one table of gains over
//! every case is designed with each case's lead fixed to its region's. The
//! worst M_s of a region's own law is reported beside the region's worst
//! under the whole law: their gap is what the table's coupling across
//! regions costs.

use std::collections::BTreeMap;

use rayon::prelude::*;
use serde::Serialize;

use super::control::RunControl;
use super::design_with;
use super::problem::DesignProblem;
use super::report::DesignReport;
use super::schedule::GainSchedule;
use super::scheduled::rename_plants;
use crate::error::{Error, Result};

/// Most lead regions of one law: each is designed on its own first.
pub const MAX_LEAD_REGIONS: usize = 64;

/// Interior boundaries on some scheduling variables, splitting the space
/// into cells that each carry one lead.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LeadRegions {
    /// The variables with boundaries, in the schedule's variable order.
    pub variables: Vec<String>,
    /// The boundaries of each, strictly increasing, in its unit.
    pub boundaries: Vec<Vec<f64>>,
    /// Each variable's index among the schedule's variables.
    #[serde(skip)]
    index: Vec<usize>,
}

impl LeadRegions {
    /// The regions of `boundaries` (by variable name) over a schedule of
    /// `variables`. Errors name `schedule.lead_regions` and
    /// `schedule.lead_regions.<name>` (not a scheduling variable, or not a
    /// non-empty strictly increasing list of finite values).
    pub fn new(variables: &[String], boundaries: &BTreeMap<String, Vec<f64>>) -> Result<Self> {
        if boundaries.is_empty() {
            return Err(Error::invalid(
                "schedule.lead_regions",
                "is empty; give boundaries for at least one scheduling variable, or omit it for one shared lead",
            ));
        }
        for (name, b) in boundaries {
            let field = format!("schedule.lead_regions.{name}");
            if !variables.contains(name) {
                return Err(Error::invalid(
                    field,
                    format!("is not a scheduling variable of the law ({variables:?})"),
                ));
            }
            let ok = !b.is_empty()
                && b.iter().all(|v| v.is_finite())
                && b.windows(2).all(|w| w[0] < w[1]);
            if !ok {
                return Err(Error::invalid(
                    field,
                    format!("is {b:?}; give one or more finite, strictly increasing boundaries"),
                ));
            }
        }
        let mut out = LeadRegions {
            variables: Vec::new(),
            boundaries: Vec::new(),
            index: Vec::new(),
        };
        for (i, v) in variables.iter().enumerate() {
            if let Some(b) = boundaries.get(v) {
                out.variables.push(v.clone());
                out.boundaries.push(b.clone());
                out.index.push(i);
            }
        }
        let cells: usize = out.boundaries.iter().map(|b| b.len() + 1).product();
        if cells > MAX_LEAD_REGIONS {
            return Err(Error::invalid(
                "schedule.lead_regions",
                format!("makes {cells} regions; the limit is {MAX_LEAD_REGIONS}"),
            ));
        }
        Ok(out)
    }

    /// The cell of the scheduling point `sigma` (the schedule's variables'
    /// values): per boundary variable, how many of its boundaries are ≤
    /// its value.
    pub fn cell_of(&self, sigma: &[f64]) -> Vec<usize> {
        self.index
            .iter()
            .zip(&self.boundaries)
            .map(|(&i, b)| {
                let v = sigma.get(i).copied().unwrap_or(f64::NAN);
                b.partition_point(|&x| x <= v)
            })
            .collect()
    }

    /// The cell in words, e.g. `300 ≤ qbar < 400, mach < 1`.
    pub fn describe(&self, cell: &[usize]) -> String {
        let parts: Vec<String> = self
            .variables
            .iter()
            .zip(&self.boundaries)
            .zip(cell)
            .map(
                |((name, b), &k)| match (k.checked_sub(1).map(|j| b[j]), b.get(k)) {
                    (None, Some(hi)) => format!("{name} < {hi}"),
                    (Some(lo), None) => format!("{name} ≥ {lo}"),
                    (Some(lo), Some(hi)) => format!("{lo} ≤ {name} < {hi}"),
                    (None, None) => format!("any {name}"),
                },
            )
            .collect();
        parts.join(", ")
    }
}

/// One lead region of a designed law.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LeadRegionOutcome {
    /// The cell: per boundary variable, how many boundaries lie at or
    /// below the region.
    pub cell: Vec<usize>,
    /// The cell in words.
    pub description: String,
    /// The region's cases (0-based job indices).
    pub cases: Vec<usize>,
    /// The lead the law flies in the region: zero and pole, rad/s.
    pub lead_zero: f64,
    /// See `lead_zero`.
    pub lead_pole: f64,
    /// `region` (the lead of the region's own law) or `shared` (the lead
    /// of the law with one lead for all cases, where that made the worst
    /// M_s over the envelope smaller).
    pub lead_origin: LeadOrigin,
    /// The worst M_s of the region's own law, designed over its cases
    /// alone with its own lead (absent where that design failed: `note`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub region_ms: Option<f64>,
    /// The region's worst M_s under the envelope's law.
    pub worst_ms: f64,
    /// Why the region flies the shared lead when its own design failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// Where a region's lead comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LeadOrigin {
    /// The region's own law's lead.
    Region,
    /// The lead shared by the whole envelope.
    Shared,
}

/// A region's own lead design: its plants (indices of the whole
/// problem's), cell, and lead and worst M_s (or why it failed).
struct RegionDesign {
    cell: Vec<usize>,
    plants: Vec<usize>,
    own: std::result::Result<(Vec<f64>, f64), String>,
}

/// The law with its lead fixed per region: the shared-lead law first (one
/// lead for all, which is one assignment of leads to the regions; its
/// outer iterations are `control`'s progress), then
/// every region's own law over its cases alone (on up to two threads), the
/// law with every region flying its own lead, and — where the shared lead
/// did better — each region switched in turn to its own lead and kept
/// there when the worst M_s does not grow. Every candidate is a complete
/// verified design over all cases; the best is returned with the regions
/// (their cases as plant indices of `problem`) and the shared-lead law's
/// worst M_s. Errors: the shared law's,
/// and interruptions; a region or candidate that fails only loses its
/// option.
pub(crate) fn design_with_region_leads(
    problem: &DesignProblem,
    control: &RunControl,
) -> Result<(DesignReport, Vec<LeadRegionOutcome>, f64)> {
    // The shared law reports its outer iterations as a scheduled law's
    // design does; the region designs and the candidates run silent, so
    // the progress stream stays one search's, in order.
    let shared = design_with(problem, control)?;
    let shared_ms = shared.ms;
    let control = &control.without_progress();
    let regions = region_designs(problem, control)?;
    let shared_theta = vec![
        shared.controller.lead_zero.unwrap_or(f64::NAN),
        shared.controller.lead_pole.unwrap_or(f64::NAN),
    ];
    let fly = |own: &[bool]| -> Result<Option<DesignReport>> {
        let mut leads = vec![shared_theta.clone(); problem.plant_count()];
        for (r, &use_own) in regions.iter().zip(own) {
            if let (true, Ok((theta, _))) = (use_own, &r.own) {
                for &k in &r.plants {
                    leads[k].clone_from(theta);
                }
            }
        }
        let mut fixed = problem.clone();
        fixed.leads = Some(leads);
        match design_with(&fixed, control) {
            Ok(d) => Ok(Some(d)),
            Err(e) if e.is_interrupt() => Err(e),
            Err(_) => Ok(None),
        }
    };
    let usable: Vec<bool> = regions.iter().map(|r| r.own.is_ok()).collect();
    let (mut best, mut choice) = (shared, vec![false; regions.len()]);
    if let Some(d) = fly(&usable)? {
        if d.ms <= best.ms {
            (best, choice) = (d, usable.clone());
        }
    }
    if choice != usable && regions.len() > 1 {
        for r in (0..regions.len()).filter(|&r| usable[r]) {
            let mut c = choice.clone();
            c[r] = true;
            if c == usable {
                // Already tried: every region on its own lead.
                continue;
            }
            if let Some(d) = fly(&c)? {
                if d.ms <= best.ms {
                    (best, choice) = (d, c);
                }
            }
        }
    }
    let outcomes = regions
        .into_iter()
        .zip(choice)
        .map(|(r, own)| region_outcome(r, own, &shared_theta, &best))
        .collect();
    Ok((best, outcomes, shared_ms))
}

/// The outcome of region `r` under the chosen law `law`, flying its own
/// lead when `own`.
fn region_outcome(
    r: RegionDesign,
    own: bool,
    shared: &[f64],
    law: &DesignReport,
) -> LeadRegionOutcome {
    let (theta, region_ms, note) = match (&r.own, own) {
        (Ok((t, ms)), true) => (t.clone(), Some(*ms), None),
        (Ok((_, ms)), false) => (shared.to_vec(), Some(*ms), None),
        (Err(e), _) => (
            shared.to_vec(),
            None,
            Some(format!("the region's own law failed: {e}")),
        ),
    };
    let worst = r
        .plants
        .iter()
        .filter_map(|&k| law.plants.get(k).map(|p| p.ms))
        .fold(f64::NEG_INFINITY, f64::max);
    LeadRegionOutcome {
        description: String::new(),
        cell: r.cell,
        cases: r.plants,
        lead_zero: theta[0],
        lead_pole: theta[1],
        lead_origin: if own {
            LeadOrigin::Region
        } else {
            LeadOrigin::Shared
        },
        region_ms,
        worst_ms: if worst.is_finite() { worst } else { law.ms },
        note,
    }
}

/// Every non-empty region's own law, designed over its plants alone.
fn region_designs(problem: &DesignProblem, control: &RunControl) -> Result<Vec<RegionDesign>> {
    let schedule = problem
        .schedule
        .as_ref()
        .ok_or_else(|| Error::invalid("schedule", "lead regions need a gain schedule"))?;
    let regions = schedule
        .lead_regions
        .as_ref()
        .ok_or_else(|| Error::invalid("schedule.lead_regions", "is missing"))?;
    if problem.structure.n_theta() == 0 {
        return Err(Error::invalid(
            "schedule.lead_regions",
            format!("the {} structure has no lead", problem.structure.name()),
        ));
    }
    let mut members: BTreeMap<Vec<usize>, Vec<usize>> = BTreeMap::new();
    for (k, p) in schedule.points.iter().enumerate() {
        members.entry(regions.cell_of(p)).or_default().push(k);
    }
    let groups: Vec<(Vec<usize>, Vec<usize>)> = members.into_iter().collect();
    let designed: Vec<Result<(Vec<f64>, f64)>> = groups
        .par_iter()
        .with_max_len(1)
        .map(|(_, plants)| region_lead(problem, schedule, plants, control))
        .collect();
    let mut out = Vec::with_capacity(groups.len());
    for ((cell, plants), d) in groups.into_iter().zip(designed) {
        let own = match d {
            Ok(v) => Ok(v),
            Err(e) if e.is_interrupt() => return Err(e),
            Err(e) => Err(e.to_string()),
        };
        out.push(RegionDesign { cell, plants, own });
    }
    Ok(out)
}

/// The regions' descriptions (cells in words, from `regions`).
pub(crate) fn describe(outcomes: &mut [LeadRegionOutcome], regions: &LeadRegions) {
    for o in outcomes {
        o.description = regions.describe(&o.cell);
    }
}

/// The lead and worst M_s of the law restricted to `plants` (indices into
/// the whole problem's plants). An error naming `plants[j]` of the region
/// is renamed to the whole problem's `plants[k]`.
fn region_lead(
    problem: &DesignProblem,
    schedule: &GainSchedule,
    plants: &[usize],
    control: &RunControl,
) -> Result<(Vec<f64>, f64)> {
    let points: Vec<Vec<f64>> = plants.iter().map(|&k| schedule.points[k].clone()).collect();
    let mut region = problem.clone();
    region.plant = problem.plant_at(plants[0]).clone();
    region.other_plants = plants[1..]
        .iter()
        .map(|&k| problem.plant_at(k).clone())
        .collect();
    region.schedule = Some(schedule.restricted_to(points));
    region.leads = None;
    let report = design_with(&region, control).map_err(|e| to_whole_problem(e, plants))?;
    let theta = vec![
        report.controller.lead_zero.unwrap_or(f64::NAN),
        report.controller.lead_pole.unwrap_or(f64::NAN),
    ];
    if theta.iter().any(|v| !v.is_finite()) {
        return Err(Error::numerical(
            "schedule.lead_regions",
            "a region's design returned no lead",
        ));
    }
    Ok((theta, report.ms))
}

/// A region design's error with its `plants[j]` (and a bare `plant`, the
/// region's first) named as the whole problem's `plants[k]`.
fn to_whole_problem(e: Error, plants: &[usize]) -> Error {
    let names: Vec<String> = plants.iter().map(|k| format!("plants[{k}]")).collect();
    rename_plants(e, &names)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn regions(b: &[(&str, Vec<f64>)]) -> Result<LeadRegions> {
        let vars = vec!["qbar".to_string(), "mach".to_string()];
        let map = b.iter().map(|(k, v)| (k.to_string(), v.clone())).collect();
        LeadRegions::new(&vars, &map)
    }

    #[test]
    fn cells_count_the_boundaries_at_or_below() {
        let r = regions(&[("mach", vec![0.9, 1.2]), ("qbar", vec![300.0])]).expect("valid");
        // The schedule's order: qbar first.
        assert_eq!(r.variables, vec!["qbar", "mach"]);
        assert_eq!(r.cell_of(&[100.0, 0.5]), vec![0, 0]);
        assert_eq!(r.cell_of(&[300.0, 0.9]), vec![1, 1]);
        assert_eq!(r.cell_of(&[500.0, 2.0]), vec![1, 2]);
        assert_eq!(r.describe(&[1, 1]), "qbar ≥ 300, 0.9 ≤ mach < 1.2");
        assert_eq!(r.describe(&[0, 0]), "qbar < 300, mach < 0.9");
    }

    #[test]
    fn bad_regions_name_the_field() {
        let e = regions(&[("alpha", vec![1.0])]).expect_err("unknown");
        assert_eq!(e.field(), Some("schedule.lead_regions.alpha"));
        let e = regions(&[("qbar", vec![2.0, 1.0])]).expect_err("decreasing");
        assert_eq!(e.field(), Some("schedule.lead_regions.qbar"));
        let e = regions(&[("qbar", vec![])]).expect_err("empty list");
        assert_eq!(e.field(), Some("schedule.lead_regions.qbar"));
        let e = regions(&[]).expect_err("no variable");
        assert_eq!(e.field(), Some("schedule.lead_regions"));
        let many: Vec<f64> = (0..70).map(f64::from).collect();
        let e = regions(&[("qbar", many)]).expect_err("too many");
        assert_eq!(e.field(), Some("schedule.lead_regions"));
    }

    #[test]
    fn region_errors_name_the_whole_problems_plants() {
        let e = to_whole_problem(
            Error::precondition("plants[1]", "plants[1] and plants[0] fail"),
            &[4, 12],
        );
        assert_eq!(e.field(), Some("plants[12]"));
        assert!(e.to_string().contains("plants[12] and plants[4]"), "{e}");
        let e = to_whole_problem(Error::precondition("plant.blocks", "x"), &[7]);
        assert_eq!(e.field(), Some("plants[7].blocks"));
    }
}
