//! The full analysis of one open loop, as reported by `waterbed analyze`.

use serde::Serialize;

use super::{
    bode_integral, closed_loop, closed_loop_stability_on, crossovers, disk_margins,
    guaranteed_margins, peak_sensitivity, unstable_poles, BodeIntegral, DiskMargin, GainMargin,
    GridResponse, GuaranteedMargins, Peak, Peaks, PhaseMargin, Stability, StabilityMethod,
    DEFAULT_DISK_SKEWS,
};
use crate::lti::{FrequencyGrid, OpenLoop};
use crate::Result;

/// Default density of the automatic grid, points per decade.
pub const DEFAULT_POINTS_PER_DECADE: usize = 60;

/// How to analyse.
#[derive(Debug, Clone, Default)]
pub struct AnalysisOptions {
    /// Frequency grid for the searches; automatic (from the poles, zeros and
    /// delay) when `None`.
    pub grid: Option<FrequencyGrid>,
    /// Density of the automatic grid (default 60 per decade).
    pub points_per_decade: Option<usize>,
    /// Skews σ of the disk margins (`None`: [`DEFAULT_DISK_SKEWS`], the
    /// balanced disk; at most [`crate::analysis::MAX_DISK_SKEWS`], finite).
    pub disk_skews: Option<Vec<f64>>,
}

/// Everything the analysis says about a loop. Field names are a contract
/// (the CLI's JSON output and the service mirror them).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AnalysisReport {
    /// Open-loop poles with Re p > 0, as [re, im].
    pub open_loop_unstable_poles: Vec<[f64; 2]>,
    /// Σ Re p_u, rad/s.
    pub sum_unstable_real: f64,
    /// Whether the closed loop is stable (the identities of Eqs. 7 and 8 assume it).
    pub closed_loop_stable: bool,
    /// How stability was decided: `closed_loop_poles` or `nyquist`.
    pub stability_method: StabilityMethod,
    /// Closed-loop poles as [re, im] (rational loops; empty with a delay).
    pub closed_loop_poles: Vec<[f64; 2]>,
    /// One entry per phase crossover, in increasing frequency.
    pub gain_margins: Vec<GainMargin>,
    /// One entry per gain crossover, in increasing frequency.
    pub phase_margins: Vec<PhaseMargin>,
    /// M_s = max|S(jω)|; ∞ (with a warning; `"Infinity"` in the reports' JSON) when a closed-loop
    /// pole lies on the imaginary axis.
    pub ms: f64,
    /// Frequency of M_s, rad/s (null when approached only as ω → ∞).
    pub ms_freq: Option<f64>,
    /// M_t = max|T(jω)|; ∞ with M_s.
    pub mt: f64,
    /// Frequency of M_t, rad/s.
    pub mt_freq: Option<f64>,
    /// s_m = 1/M_s (Eq. 6).
    pub stability_margin: f64,
    /// Margins guaranteed by M_s (Eq. 7).
    pub guaranteed: GuaranteedMargins,
    /// Disk margins, one per skew asked for (the balanced disk, σ = 0, by
    /// default): the simultaneous gain and phase variation tolerated.
    pub disk_margins: Vec<DiskMargin>,
    /// Eq. 8; null for a biproper loop (with a warning).
    pub bode_integral: Option<BodeIntegral>,
    /// Relative degree of L.
    pub relative_degree: i64,
    /// Total delay, s.
    pub delay: f64,
    /// Frequency range searched, rad/s.
    pub grid: GridInfo,
    /// What the analysis could not do or found doubtful, in words.
    pub warnings: Vec<String>,
    /// The sample time T, s, of a discrete loop (analysed on the unit
    /// circle up to π/T; see [`crate::analysis::discrete`]); absent for a
    /// continuous loop.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sample_time: Option<f64>,
}

/// The grid used for the searches.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GridInfo {
    /// Lowest grid frequency, rad/s.
    pub w_min: f64,
    /// Highest grid frequency, rad/s.
    pub w_max: f64,
    /// Number of grid frequencies.
    pub points: usize,
}

fn pair(z: &num_complex::Complex64) -> [f64; 2] {
    [z.re, z.im]
}

/// Analyse L under negative feedback: stability, all margins, peaks, Eq. 7
/// and Eq. 8. Errors (precondition) for an improper loop.
///
/// ```
/// use waterbed::analysis::{analyze, AnalysisOptions};
/// use waterbed::lti::{Block, OpenLoop, TransferFunction};
///
/// // L = 2/(s + 1)³: gain margin 4 (12.04 dB) at √3 rad/s.
/// let tf = TransferFunction::new(&[2.0], &[1.0, 3.0, 3.0, 1.0])?;
/// let r = analyze(&OpenLoop::new(vec![Block::Tf(tf)])?, &AnalysisOptions::default())?;
/// assert!(r.closed_loop_stable);
/// let gm = r.gain_margins.iter().find(|m| m.critical).unwrap();
/// assert!((gm.factor - 4.0).abs() < 1e-10 && (gm.freq - 3f64.sqrt()).abs() < 1e-10);
/// # Ok::<(), waterbed::Error>(())
/// ```
pub fn analyze(l: &OpenLoop, opts: &AnalysisOptions) -> Result<AnalysisReport> {
    check_loop(l)?;
    let mut warnings = structure_warnings(l);
    let grid = match &opts.grid {
        Some(g) => g.clone(),
        None => FrequencyGrid::auto(
            l,
            opts.points_per_decade.unwrap_or(DEFAULT_POINTS_PER_DECADE),
        ),
    };
    let g = GridResponse::new(l, &grid);
    if opts.grid.is_none() && l.delay() > 0.0 {
        warnings.extend(grid_top_warning(l, &g));
    }

    let pu = unstable_poles(l);
    let sum_re: f64 = pu.iter().map(|p| p.re).sum::<f64>() + 0.0;
    let stability = closed_loop_stability_on(l, &g)?;
    warnings.extend(stability.warnings.iter().cloned());
    if !stability.stable {
        warnings.push(
            "closed loop is UNSTABLE: margins and peaks below describe an unstable loop".into(),
        );
    }

    let margins = crossovers(l, &g);
    warnings.extend(margins.warnings.iter().cloned());
    let resonances = resonance_frequencies(l, &stability);
    let peaks = peaks_of(l, &g, &stability, &resonances, &mut warnings);
    let skews = opts.disk_skews.as_deref().unwrap_or(&DEFAULT_DISK_SKEWS);
    crate::analysis::disk::check_skews(skews, "disk_skews")?;
    // The disks of a loop whose M_s is unbounded are empty, as those of an
    // unstable one.
    let disk_stable = stability.stable && peaks.ms.value.is_finite();
    let disks = disk_margins(l, &g, &resonances, skews, disk_stable);
    // Split (and check the grid's resolution) at the peak, the gain
    // crossovers and the lightly damped modes, where ln|S| can have features
    // narrower than the grid spacing.
    let mut split: Vec<f64> = peaks.ms.freq.into_iter().collect();
    split.extend(margins.phase_margins.iter().map(|m| m.freq));
    split.extend(resonances.iter().copied());
    let bode = match bode_integral(l, &g, sum_re, stability.stable, &split) {
        Ok(b) => {
            warnings.extend(b.notes.iter().cloned());
            Some(b)
        }
        Err(e) => {
            warnings.push(format!("Bode integral not computed: {e}"));
            None
        }
    };

    Ok(AnalysisReport {
        open_loop_unstable_poles: pu.iter().map(pair).collect(),
        sum_unstable_real: sum_re,
        closed_loop_stable: stability.stable,
        stability_method: stability.method,
        closed_loop_poles: stability.closed_loop_poles.iter().map(pair).collect(),
        gain_margins: margins.gain_margins,
        phase_margins: margins.phase_margins,
        ms: peaks.ms.value,
        ms_freq: peaks.ms.freq,
        mt: peaks.mt.value,
        mt_freq: peaks.mt.freq,
        // min |1 + L| beyond f64 (a gain near f64::MAX): its largest value.
        stability_margin: (1.0 / peaks.ms.value).min(f64::MAX),
        guaranteed: guaranteed_margins(peaks.ms.value),
        disk_margins: disks,
        bode_integral: bode,
        relative_degree: l.relative_degree(),
        delay: l.delay(),
        grid: GridInfo {
            w_min: grid.first(),
            w_max: grid.last(),
            points: grid.len(),
        },
        warnings,
        sample_time: None,
    })
}

/// Refuses a loop the analysis does not define: improper, L ≡ −1, or
/// biproper with a delay (a closed loop of neutral type).
fn check_loop(l: &OpenLoop) -> Result<()> {
    l.require_proper("loop")?;
    if l.delay() == 0.0 && l.den().add(l.num()).is_zero() {
        return Err(crate::Error::precondition(
            "loop",
            "1 + L(s) is identically zero (L ≡ −1): the closed loop is not defined",
        ));
    }
    if l.delay() > 0.0 && l.relative_degree() == 0 {
        return Err(crate::Error::precondition(
            "loop",
            "a loop with a delay must be strictly proper: with L(∞) ≠ 0 the closed loop is of neutral type",
        ));
    }
    Ok(())
}

/// What the loop's structure deserves a word on: pole-zero cancellations
/// between blocks and each block's own notes.
fn structure_warnings(l: &OpenLoop) -> Vec<String> {
    let mut warnings = Vec::new();
    for c in l.cancellations() {
        let what = if c.unstable {
            "unstable pole cancelled by a zero — hidden instability: the mode is still in the closed loop"
        } else {
            "stable pole-zero cancellation (hidden, stable mode)"
        };
        warnings.push(format!(
            "blocks[{}] pole [{:.6}, {:.6}] and blocks[{}] zero [{:.6}, {:.6}]: {what}",
            c.pole_block, c.pole.re, c.pole.im, c.zero_block, c.zero.re, c.zero.im
        ));
    }
    for (i, b) in l.blocks().iter().enumerate() {
        for note in b.notes() {
            warnings.push(format!("blocks[{i}] ({}): {note}", b.kind()));
        }
    }
    warnings
}

/// The frequencies (rad/s) of lightly damped closed-loop poles and
/// open-loop poles and zeros near the axis (|Re| < 0.2·|p|): candidate peak
/// locations a grid could miss.
fn resonance_frequencies(l: &OpenLoop, stability: &Stability) -> Vec<f64> {
    stability
        .closed_loop_poles
        .iter()
        .chain(l.poles())
        .chain(l.zeros())
        .filter(|p| p.im > 0.0 && p.re.abs() < 0.2 * p.norm())
        .map(|p| p.im)
        .collect()
}

/// M_s and M_t (Eq. 6's peaks) from the grid `g` and the `resonances`
/// (rad/s), raised to narrow closed-loop resonances and to ∞ for a marginal
/// loop, with the warnings that go with them.
fn peaks_of(
    l: &OpenLoop,
    g: &GridResponse,
    stability: &Stability,
    resonances: &[f64],
    warnings: &mut Vec<String>,
) -> Peaks {
    let mut peaks = peak_sensitivity(l, g, resonances);
    if stability.stable && l.delay() == 0.0 {
        warnings.extend(narrow_resonance_peaks(l, stability, &mut peaks));
    }
    if stability.marginal {
        // 1 + L vanishes on the axis: |S| and |T| are unbounded there.
        let freq = stability.marginal_freq.or(peaks.ms.freq);
        peaks.ms = crate::analysis::Peak {
            value: f64::INFINITY,
            freq,
        };
        peaks.mt = peaks.ms;
        warnings.push(format!(
            "M_s = ∞: a closed-loop pole lies on the imaginary axis{}, so |S(jω)| is unbounded and no margin is guaranteed",
            freq.map_or(String::new(), |w| format!(" at ω ≈ {w:.6} rad/s"))
        ));
    }
    if peaks.ms.value == f64::INFINITY && peaks.ms.freq.is_none() {
        warnings.push(
            "M_s = ∞: 1 + L(∞) = 0, so |S(jω)| grows without bound as ω → ∞ and no margin is guaranteed"
                .into(),
        );
    } else if peaks.ms.freq.is_none() {
        warnings.push("M_s is approached only as ω → ∞".into());
    }
    peaks
}

/// Raises M_s and M_t to the heights of the closed-loop resonances too
/// narrow for the peak search (damping below
/// [`closed_loop::NARROW_RESONANCE`]), taken from the factored form, and
/// says so; where a pole is not known well enough for that, says that |S|
/// may peak higher than reported.
fn narrow_resonance_peaks(l: &OpenLoop, st: &Stability, peaks: &mut Peaks) -> Vec<String> {
    let mut notes = Vec::new();
    for (k, found) in closed_loop::narrow_resonances(l, &st.closed_loop_poles, &st.pole_errors) {
        let q = st.closed_loop_poles[k];
        let Some(rp) = found else {
            notes.push(format!(
                "the closed-loop pole [{:.6e}, {:.6e}] is damped less than the peak search \
                 resolves in ω and known only to ±{:.1e}: |S| may peak higher than reported \
                 near ω = {:.6e} rad/s",
                q.re, q.im, st.pole_errors[k].re, q.im
            ));
            continue;
        };
        let raised = rp.ms > peaks.ms.value;
        if raised {
            peaks.ms = Peak {
                value: rp.ms,
                freq: Some(rp.freq),
            };
        }
        if rp.mt > peaks.mt.value {
            peaks.mt = Peak {
                value: rp.mt,
                freq: Some(rp.freq),
            };
        }
        if raised {
            notes.push(format!(
                "M_s = {:.6e} at ω = {:.6e} rad/s from the closed-loop factored form: the \
                 pole [{:.6e}, {:.6e}] (damping {:.1e}) makes a resonance narrower than \
                 sampling in ω resolves; relative error ≤ {:.1e}",
                rp.ms,
                rp.freq,
                q.re,
                q.im,
                -q.re / q.norm(),
                rp.rel_error
            ));
        }
    }
    notes
}

/// With a delay the automatic grid stops at 100× the fastest corner even
/// where |L| is still above [`crate::lti::NEGLIGIBLE_GAIN`] (a loop of
/// relative degree 1 falls slowly). When the delay turns far enough between
/// the top and the frequency where |L| reaches that level (estimated from
/// |L| ∝ ω^−r, r the relative degree) to put phase crossovers there, those
/// are not enumerated, and this says so; a tiny delay gives no warning.
fn grid_top_warning(l: &OpenLoop, g: &GridResponse) -> Option<String> {
    let (&w_top, &l_top) = (g.w.last()?, g.l.last()?);
    let mag = l_top.norm();
    let r = l.relative_degree().max(1) as f64;
    let w_negligible = w_top * (mag / crate::lti::NEGLIGIBLE_GAIN).powf(1.0 / r);
    let turns = l.delay() * (w_negligible - w_top);
    (mag > crate::lti::NEGLIGIBLE_GAIN && turns >= std::f64::consts::FRAC_PI_2).then(|| {
        format!(
            "the automatic grid ends at {w_top:.6e} rad/s where |L| = {mag:.3e}: the delay's \
             phase crossovers above it (gain margins from {:.2} dB up) are not enumerated; \
             give a grid to search them",
            -20.0 * mag.log10()
        )
    })
}
