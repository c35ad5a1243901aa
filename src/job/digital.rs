//! The `implementation` section of a design job: design the gains for the
//! sampled-data loop the flight computer runs, `{"sample_rate_hz": 40,
//! "discretization": "tustin", "computation_delay_samples": 1}`.
//!
//! Method (the w-plane design of digital control): the plant is sampled
//! behind a zero-order hold (its delay exactly, by the modified
//! z-transform), the computation delay adds z^{−k}, and the sampled plant
//! P_d(z) is mapped to the w-plane by the inverse of Tustin's map,
//! P̃(s) = P_d((1 + sT/2)/(1 − sT/2)) — rational in s. The controller C(s)
//! whose Tustin map C_d(z) = C(2(z − 1)/(T(z + 1))) flies gives on the unit
//! circle exactly C(jω')·P̃(jω') with ω' = (2/T)·tan(ωT/2), and the unit
//! disk maps onto the left half plane: M_s, margins and closed-loop
//! stability of the digital loop are those of the continuous loop C·P̃. So
//! the ordinary design (the CCP of SOCPs; the gains stay linear) runs on
//! P̃ with the frequency limits (cap, Ω₁, lead box, structural modes)
//! warped to ω'. The designed law is then rechecked on the unit circle by
//! the discrete analysis, independently of the w-plane: the report's
//! `analysis` is that of the digital loop (frequencies in rad/s, poles in
//! z, the discrete Bode integral), and `implementation` gives the law in z.

use serde::{Deserialize, Serialize};

use crate::analysis::discrete_response::discrete_time_response;
use crate::analysis::time_response::{TimeResponse, TimeResponseSpec};
use crate::analysis::{analyze_discrete, AnalysisOptions, AnalysisReport};
use crate::design::{ControllerReport, DesignReport, ImplementationReport};
use crate::limits::{discrete_limit_report, HardwareLimits, LimitReport};
use crate::lti::{
    c2d, d2c_tustin, Block, DiscreteBlock, DiscreteLoop, Discretization, LoopSpec, OpenLoop,
    MAX_DELAY_SAMPLES,
};
use crate::{Error, Result};

use super::design::{DesignLimitsSpec, DesignSection};

/// How the digital controller is obtained from the continuous one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerDiscretization {
    /// Tustin's bilinear map (the only one so far).
    #[default]
    #[serde(alias = "CONTROLLER_DISCRETIZATION_TUSTIN")]
    Tustin,
}

/// `implementation`: the sample rate, the controller's discretization and
/// the computation delay.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Implementation {
    /// The control law's sample rate, Hz.
    pub sample_rate_hz: f64,
    /// `"tustin"` (default).
    #[serde(default)]
    pub discretization: ControllerDiscretization,
    /// Whole samples between reading the sensor and writing the actuator
    /// (default 0).
    #[serde(default)]
    pub computation_delay_samples: usize,
}

/// The sampled plants of a digital design and the frequency warp.
#[derive(Debug, Clone)]
pub struct DigitalPlan {
    spec: Implementation,
    dt: f64,
    /// Each plant sampled, with the computation delay appended.
    plants: Vec<Vec<DiscreteBlock>>,
}

impl Implementation {
    /// The plan for `plants` (continuous blocks, each with the field path
    /// its errors name: `plant` or `plants[i]`); other errors name
    /// `implementation.…`.
    pub fn plan(&self, plants: &[(&LoopSpec, String)]) -> Result<DigitalPlan> {
        let f = self.sample_rate_hz;
        if !(f.is_finite() && (1e-12..=1e12).contains(&f)) {
            return Err(Error::invalid(
                "implementation.sample_rate_hz",
                format!("is {f}; the sample rate must be a positive number of Hz (1e-12 to 1e12)"),
            ));
        }
        if self.computation_delay_samples > MAX_DELAY_SAMPLES {
            return Err(Error::invalid(
                "implementation.computation_delay_samples",
                format!(
                    "is {}; at most {MAX_DELAY_SAMPLES} samples",
                    self.computation_delay_samples
                ),
            ));
        }
        let dt = 1.0 / f;
        let plants = plants
            .iter()
            .map(|(spec, field)| self.sample(spec, field, dt))
            .collect::<Result<Vec<_>>>()?;
        Ok(DigitalPlan {
            spec: *self,
            dt,
            plants,
        })
    }

    /// `plant` behind a zero-order hold at `dt` s, then the computation
    /// delay; errors name `field`.
    fn sample(&self, plant: &LoopSpec, field: &str, dt: f64) -> Result<Vec<DiscreteBlock>> {
        let blocks = plant.to_open_loop(field)?.blocks().to_vec();
        let sampled = c2d(&blocks, dt, Discretization::Zoh).map_err(|e| e.within(field))?;
        let mut out = vec![sampled];
        if self.computation_delay_samples > 0 {
            out.push(DiscreteBlock::delay(self.computation_delay_samples, dt)?);
        }
        DiscreteLoop::new(out.clone()).map_err(|e| e.within(field))?;
        Ok(out)
    }
}

impl DigitalPlan {
    /// Sample time T, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// P̃(s) = P_d((1 + sT/2)/(1 − sT/2)) of each plant, the w-plane
    /// plants (errors name `plants[i]`, or `plant` for a single one).
    pub fn w_plane_plants(&self) -> Result<Vec<OpenLoop>> {
        let single = self.plants.len() == 1;
        self.plants
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let field = if single {
                    "plant".to_string()
                } else {
                    format!("plants[{i}]")
                };
                w_plane_plant(p).map_err(|e| e.within(&field))
            })
            .collect()
    }

    /// ω' = (2/T)·tan(ωT/2) for a frequency ω rad/s below π/T; `field`
    /// names it in the error.
    pub fn warp(&self, w: f64, field: &str) -> Result<f64> {
        let nyquist = std::f64::consts::PI / self.dt;
        if !(w.is_finite() && w > 0.0 && w < nyquist) {
            return Err(Error::invalid(
                field,
                format!(
                    "is {w}; with implementation.sample_rate_hz = {} a frequency must lie in (0, π/T) = (0, {nyquist}) rad/s",
                    self.spec.sample_rate_hz
                ),
            ));
        }
        Ok(2.0 / self.dt * (w * self.dt / 2.0).tan())
    }

    /// ω = (2/T)·atan(ω'T/2), the inverse of [`DigitalPlan::warp`].
    pub fn unwarp(&self, w: f64) -> f64 {
        2.0 / self.dt * (w * self.dt / 2.0).atan()
    }

    /// The limits with their frequencies warped (the hardware fields feed
    /// the limit report and keep their units).
    pub fn warp_limits(&self, limits: &DesignLimitsSpec) -> Result<DesignLimitsSpec> {
        let mut out = limits.clone();
        out.bandwidth_cap = self.warp(limits.bandwidth_cap, "limits.bandwidth_cap")?;
        for (i, m) in out.structural_modes.iter_mut().enumerate() {
            m.freq = self.warp(m.freq, &format!("limits.structural_modes[{i}].freq"))?;
        }
        Ok(out)
    }

    /// The design section with Ω₁ and the lead box warped.
    pub fn warp_design(&self, design: &DesignSection) -> Result<DesignSection> {
        let mut out = *design;
        out.omega_1 = self.warp(design.omega_1, "design.omega_1")?;
        if let Some([lo, hi]) = design.controller.lead_zero {
            out.controller.lead_zero = Some([
                self.warp(lo, "design.controller.lead_zero")?,
                self.warp(hi, "design.controller.lead_zero")?,
            ]);
        }
        Ok(out)
    }

    /// Rechecks the designed law on the unit circle, plant by plant: the
    /// report's `analysis` becomes the digital loop's (the worst plant's),
    /// `ms_freq` is unwarped, `implementation` gives the law in z and both
    /// M_s values, and `limit` is the digital loop's distance to the limit
    /// in discrete form (with the hardware limits `hw` and Ω₁ = `omega_1`
    /// rad/s, unwarped); each of `plants` gets its own.
    pub fn finish(
        &self,
        report: &mut DesignReport,
        hw: &HardwareLimits,
        omega_1: f64,
    ) -> Result<()> {
        let law = digital_law(&report.controller, self.dt)?;
        let (num, den) = law.rational().rational();
        let multi = self.plants.len() > 1;
        let mut checked = Vec::with_capacity(self.plants.len());
        for (i, plant) in self.plants.iter().enumerate() {
            let controller = report
                .plants
                .get(i)
                .and_then(|p| p.controller.as_ref())
                .unwrap_or(&report.controller);
            let field = format!("plants[{i}]");
            checked.push(self.recheck(controller, plant, hw, omega_1).map_err(|e| {
                if multi {
                    e.within(&field)
                } else {
                    e
                }
            })?);
        }
        let (mut analyses, limits): (Vec<AnalysisReport>, Vec<Result<LimitReport>>) =
            checked.into_iter().unzip();
        let worst = (0..analyses.len())
            .max_by(|&a, &b| analyses[a].ms.total_cmp(&analyses[b].ms).then(b.cmp(&a)))
            .unwrap_or(0);
        report.implementation = Some(ImplementationReport {
            sample_rate_hz: self.spec.sample_rate_hz,
            sample_time: self.dt,
            discretization: "tustin".into(),
            computation_delay_samples: self.spec.computation_delay_samples,
            controller_num: num.coeffs().to_vec(),
            controller_den: den.coeffs().to_vec(),
            w_plane_ms: report.ms,
            ms: analyses[worst].ms,
        });
        report.ms_freq = report.ms_freq.map(|w| self.unwarp(w));
        report.warnings.push(format!(
            "digital design at {} Hz: the controller gains and lead (rad/s) are those of the \
             continuous C(s) whose Tustin map at T = {} s is the law (implementation.controller_num/den, in z); \
             `analysis` is the digital loop's on the unit circle and `limit` its distance to the \
             limit in discrete form; `constraints` are in the w-plane (ω' = (2/T)tan(ωT/2))",
            self.spec.sample_rate_hz, self.dt
        ));
        // The w-plane analysis's own warnings (e.g. no Bode integral for its
        // biproper loop) give way to the digital loop's.
        let stale = std::mem::take(&mut report.analysis.warnings);
        report.warnings.retain(|w| !stale.contains(w));
        report
            .warnings
            .extend(analyses[worst].warnings.iter().cloned());
        let mut limits: Vec<Option<LimitReport>> = limits
            .into_iter()
            .enumerate()
            .map(|(i, limit)| {
                limit
                    .map_err(|e| {
                        let which = if multi {
                            format!(" for plants[{i}]")
                        } else {
                            String::new()
                        };
                        report
                            .warnings
                            .push(format!("limit section{which} not computed: {e}"));
                    })
                    .ok()
            })
            .collect();
        for (p, (a, limit)) in report.plants.iter_mut().zip(analyses.iter().zip(&limits)) {
            p.ms = a.ms;
            p.ms_freq = a.ms_freq;
            p.mt = a.mt;
            p.analysis = a.clone();
            p.limit.clone_from(limit);
        }
        report.limit = limits.swap_remove(worst);
        report.analysis = analyses.swap_remove(worst);
        Ok(())
    }

    /// The unit-circle analysis of `controller`'s Tustin law on one sampled
    /// plant, and that loop's distance to the limit.
    fn recheck(
        &self,
        controller: &ControllerReport,
        plant: &[DiscreteBlock],
        hw: &HardwareLimits,
        omega_1: f64,
    ) -> Result<(AnalysisReport, Result<LimitReport>)> {
        let mut blocks = vec![digital_law(controller, self.dt)?];
        blocks.extend(plant.iter().cloned());
        let l = DiscreteLoop::new(blocks)?;
        let analysis = analyze_discrete(&l, &AnalysisOptions::default())?;
        let sampled = DiscreteLoop::new(plant.to_vec())?;
        let limit = discrete_limit_report(&l, &analysis, Some(&sampled), hw, Some(omega_1));
        Ok((analysis, limit))
    }
}

impl DigitalPlan {
    /// The step responses of the digital loops at their sample instants
    /// (the law in z on each sampled plant), or `None` with the reason in
    /// the warnings; the top-level one is the worst plant's, as `analysis`.
    /// Call after [`DigitalPlan::finish`].
    pub fn add_time_response(&self, spec: &TimeResponseSpec, report: &mut DesignReport) {
        if report.plants.is_empty() {
            let Some(plant) = self.plants.first() else {
                return;
            };
            let stable = report.analysis.closed_loop_stable;
            let controller = report.controller.clone();
            report.time_response =
                self.respond(&controller, plant, spec, stable, &mut report.warnings);
            return;
        }
        let mut notes = Vec::new();
        for p in report.plants.iter_mut() {
            let Some(plant) = self.plants.get(p.index) else {
                continue;
            };
            let controller = p
                .controller
                .clone()
                .unwrap_or_else(|| report.controller.clone());
            let mut mine = Vec::new();
            let stable = p.analysis.closed_loop_stable;
            p.time_response = self.respond(&controller, plant, spec, stable, &mut mine);
            notes.extend(
                mine.into_iter()
                    .map(|n| format!("plants[{}]: {n}", p.index)),
            );
        }
        report.warnings.extend(notes);
        let worst = report
            .plants
            .iter()
            .filter(|p| p.analysis == report.analysis)
            .find_map(|p| p.time_response.clone());
        report.time_response = worst;
    }

    /// The responses of `controller`'s law on one sampled plant.
    fn respond(
        &self,
        controller: &ControllerReport,
        plant: &[DiscreteBlock],
        spec: &TimeResponseSpec,
        stable: bool,
        warnings: &mut Vec<String>,
    ) -> Option<TimeResponse> {
        let law = match digital_law(controller, self.dt) {
            Ok(law) => law,
            Err(e) => {
                warnings.push(format!("time_response not computed: {e}"));
                return None;
            }
        };
        super::response::respond_with_or_warn(stable, warnings, || {
            discrete_time_response(Some(&[law]), plant, self.dt, spec)
        })
    }
}

/// P̃(s) of one sampled plant: its realization through the inverse
/// Tustin map, as one exact rational block.
fn w_plane_plant(plant: &[DiscreteBlock]) -> Result<OpenLoop> {
    let dt = plant.first().map_or(1.0, DiscreteBlock::dt);
    let r = DiscreteLoop::new(plant.to_vec())?.realization()?;
    let w = d2c_tustin(&r, dt)?;
    let block: Block = crate::lti::realization_block(&w)?;
    OpenLoop::new(vec![block])
}

/// The Tustin map of the designed controller at `dt`.
fn digital_law(c: &ControllerReport, dt: f64) -> Result<DiscreteBlock> {
    let block = c.to_block()?;
    c2d(
        std::slice::from_ref(&block),
        dt,
        Discretization::Tustin { prewarp: None },
    )
}
