//! Peers' margin and stability test suites, ported: python-control
//! (`control/tests/margin_test.py`, `control/tests/nyquist_test.py`),
//! ControlSystems.jl (`lib/ControlSystemsBase/test/test_analysis.jl`) and
//! Octave's control package (`inst/margin.m` and the demos that call
//! `margin`).
//!
//! Every loop is checked twice:
//!
//! * against the exact values in `tests/golden/peers.json`, written by
//!   `tests/golden/gen_peers.py` in 80-digit arithmetic from the loop's own
//!   coefficients (crossovers as polynomial roots, closed-loop stability from
//!   the roots of D + N *and* from the Nyquist winding, M_s polished to 1e-30
//!   in ln ω): every crossover the exact computation finds must be reported
//!   and no other, frequencies and gain-margin factors to [`RTOL`] relative,
//!   phase margins to [`PM_ATOL_DEG`], the stability verdict and the number
//!   of closed-loop poles in the right half plane equal, M_s to [`MS_RTOL`];
//! * against the peer's own expected values at the peer's own tolerance
//!   (numpy's `assert_allclose`: |a − b| ≤ atol + rtol·|b|; Julia's `≈`:
//!   |a − b| ≤ max(atol, rtol·max(|a|, |b|)), rtol = √ε by default; Octave's
//!   `assert (a, b, tol)` with tol > 0: |a − b| ≤ tol). Where the peer's value
//!   is imprecise the case says so, and its size is checked against the exact
//!   value (so the claim cannot silently go stale).
//!
//! Discrete-time and frequency-response-data cases of the peers are not
//! ported (waterbed analyses continuous-time models only); plotting-only
//! tests have nothing to port. Each test lists every failing case before it
//! fails; run with `--nocapture` to see the largest errors.

use std::collections::BTreeMap;

use serde::Deserialize;
use waterbed::analysis::{analyze, AnalysisOptions, AnalysisReport};
use waterbed::lti::{LoopSpec, OpenLoop};

const GOLDEN: &str = include_str!("golden/peers.json");

/// Frequencies and gain-margin factors against the exact values, relative.
const RTOL: f64 = 1e-10;
/// Phase margins against the exact values, degrees.
const PM_ATOL_DEG: f64 = 1e-8;
/// M_s against the exact value, relative.
const MS_RTOL: f64 = 1e-10;
/// With a delay the automatic grid stops where |L| < 1e-5 (docs/cli.md): phase
/// crossovers with a gain margin above this factor (a decade inside that
/// top) are neither required nor checked (the exact file lists them up to a
/// factor 2e5).
const DELAY_GM_FACTOR_SEARCHED: f64 = 1e4;

#[derive(Deserialize)]
struct Golden {
    cases: Vec<Exact>,
}

#[derive(Deserialize, Clone)]
struct ExactGm {
    freq: f64,
    factor: f64,
}

#[derive(Deserialize, Clone)]
struct ExactPm {
    freq: f64,
    deg: f64,
}

#[derive(Deserialize)]
struct Exact {
    name: String,
    #[serde(rename = "loop")]
    spec: LoopSpec,
    gain_margins: Vec<ExactGm>,
    phase_margins: Vec<ExactPm>,
    closed_loop_stable: bool,
    closed_loop_rhp: usize,
    marginal: bool,
    open_loop_rhp: usize,
    ms: Option<f64>,
    ms_freq: Option<f64>,
}

/// A peer's tolerance.
#[derive(Clone, Copy, Debug)]
enum Tol {
    /// numpy `assert_allclose(actual, desired, rtol, atol)`.
    Numpy { rtol: f64, atol: f64 },
    /// Julia `isapprox(a, b; rtol, atol)`.
    Julia { rtol: f64, atol: f64 },
    /// Octave `assert (a, b, tol)` with tol > 0.
    Octave(f64),
}

impl Tol {
    fn ok(self, ours: f64, peer: f64) -> bool {
        let d = (ours - peer).abs();
        match self {
            Tol::Numpy { rtol, atol } => d <= atol + rtol * peer.abs(),
            Tol::Julia { rtol, atol } => d <= atol.max(rtol * ours.abs().max(peer.abs())),
            Tol::Octave(t) => d <= t,
        }
    }
}

const fn np(atol: f64) -> Tol {
    Tol::Numpy { rtol: 1e-7, atol }
}
/// Julia's default: rtol = √ε.
const JL: Tol = Tol::Julia {
    rtol: 1.4901161193847656e-8,
    atol: 0.0,
};
const fn jl_atol(atol: f64) -> Tol {
    Tol::Julia { rtol: 0.0, atol }
}

/// One expectation of a peer's test.
#[derive(Clone, Copy, Debug)]
enum Peer {
    /// A gain margin: phase crossover at `freq` with factor 1/|L| = `factor`
    /// (both to `tol`).
    Gm { freq: f64, factor: f64, tol: Tol },
    /// A phase crossover with L(jω) = `gain` > 0 (python-control's
    /// `phase_crossover_frequencies`): not a gain margin, so none of ours is
    /// within `tol` of `freq`.
    PositiveCrossing { freq: f64, tol: Tol },
    /// A phase margin of `deg` at `freq` (both to `tol`; degrees compared
    /// modulo 360).
    Pm { freq: f64, deg: f64, tol: Tol },
    /// A phase margin at `freq` of at least `deg`.
    PmAtLeast { freq: f64, deg: f64, tol: Tol },
    /// gm = inf: no gain margin at all.
    NoGm,
    /// pm = inf (no gain crossover; also delay margin = inf).
    NoPm,
    /// Exactly this many gain crossovers.
    PmCount(usize),
    /// python-control's stability margin sm = min |1 + L| = 1/M_s at `freq`.
    Sm { sm: f64, freq: f64, tol: Tol },
    /// The smallest delay margin, s.
    DelayMargin { dm: f64, tol: Tol },
    /// Every gain margin satisfies its definition: Im L(jω) = 0 and
    /// 1/(−Re L) = factor, both to `atol`.
    GmDefinition { atol: f64 },
    /// Every phase margin satisfies its definition with the delay margin:
    /// |1 + L(jω)e^{−jω·dm}| ≤ `atol`.
    DelayMarginDefinition { atol: f64 },
    /// The closed-loop verdict stated by the peer's test.
    Stable(bool),
    /// The peer's value for a frequency or margin is imprecise: the exact
    /// value `exact` (a closed form, or the golden file) differs from the
    /// peer's `peer` by at least `at_least` relative; waterbed is tested
    /// against the exact value.
    Imprecise {
        what: &'static str,
        peer: f64,
        exact: f64,
        at_least: f64,
    },
}

use Peer::*;

/// The cases: name in peers.json → (source, the peer's expectations).
fn peer_cases() -> Vec<(&'static str, &'static str, Vec<Peer>)> {
    const PC_MARGIN: &str = "python-control control/tests/margin_test.py";
    const PC_NYQ: &str = "python-control control/tests/nyquist_test.py";
    const CSJ: &str = "ControlSystems.jl lib/ControlSystemsBase/test/test_analysis.jl";
    const OCT: &str = "gnu-octave/pkg-control";
    let tsys = np(1.5e-3); // test_margin_sys: atol 1.5e-3
    let tsys_all = np(1.5e-2); // test_stability_margins (returnall): atol 1.5e-2
    let pcf = np(1.5e-3); // test_phase_crossover_frequencies: atol 1.5e-3
    vec![
        // margin_test.py, fixture `tsys` #1, test_stability_margins / test_margin_sys:
        // (inf, inf, inf, nan, nan, nan).
        ("pc_tsys_1", PC_MARGIN, vec![NoGm, NoPm]),
        // `tsys` #2: (2., inf, 0.4170, 1.7321, nan, 1.6620); returnall sm [1.25, 0.417].
        // Also test_phase_crossover_frequencies: omega [1.7325, 0.], gain [-0.5, 0.25].
        // Exact: GM 2 at √3 (den(j√3) = −2). Peer's 1.7325 is imprecise (4.5e-4 off).
        (
            "pc_tsys_2",
            PC_MARGIN,
            vec![
                Gm {
                    freq: 1.7321,
                    factor: 2.0,
                    tol: tsys,
                },
                NoPm,
                Sm {
                    sm: 0.4170,
                    freq: 1.6620,
                    tol: tsys_all,
                },
                Gm {
                    freq: 1.7325,
                    factor: 2.0,
                    tol: pcf,
                },
                PositiveCrossing {
                    freq: 0.0,
                    tol: pcf,
                },
                Imprecise {
                    what: "phase crossover (test_phase_crossover_frequencies)",
                    peer: 1.7325,
                    exact: 3f64.sqrt(),
                    at_least: 2e-4,
                },
            ],
        ),
        // `tsys` #3 (StateSpace [[1,4],[3,2]], [[1],[-4]], [[1,0]], [[0]]):
        // (inf, 147.0743, inf, nan, 2.5483, nan).
        (
            "pc_tsys_3_ss",
            PC_MARGIN,
            vec![
                NoGm,
                Pm {
                    freq: 2.5483,
                    deg: 147.0743,
                    tol: tsys,
                },
            ],
        ),
        // `tsys` #4: (2.2716, 97.5941, 0.5591, 10.0053, 0.0850, 9.9918);
        // returnall pm [97.5941, -157.7844, 134.7359] at [0.0850, 0.9373, 1.0919].
        (
            "pc_tsys_4",
            PC_MARGIN,
            vec![
                Gm {
                    freq: 10.0053,
                    factor: 2.2716,
                    tol: tsys,
                },
                Pm {
                    freq: 0.0850,
                    deg: 97.5941,
                    tol: tsys,
                },
                Pm {
                    freq: 0.9373,
                    deg: -157.7844,
                    tol: tsys_all,
                },
                Pm {
                    freq: 1.0919,
                    deg: 134.7359,
                    tol: tsys_all,
                },
                Sm {
                    sm: 0.5591,
                    freq: 9.9918,
                    tol: tsys_all,
                },
                PmCount(3),
            ],
        ),
        // `tsys` #5: 1/(1+s), no crossovers. test_phase_crossover_frequencies: 1/(s+1)
        // has omega [0.], gain [1.] (positive: no gain margin).
        (
            "pc_tsys_5",
            PC_MARGIN,
            vec![
                NoGm,
                NoPm,
                PositiveCrossing {
                    freq: 0.0,
                    tol: pcf,
                },
            ],
        ),
        // `tsys` #6: 3(10+s)/(2+s), no crossovers (biproper).
        ("pc_tsys_6", PC_MARGIN, vec![NoGm, NoPm]),
        // `tsys` #7: 0.01(10−s)/((2+s)(1+s)): (300.0, inf, 0.9917, 5.6569, nan, 2.3171).
        // Exact: GM 300 at √32 (L(j√32) = −0.01/3).
        (
            "pc_tsys_7",
            PC_MARGIN,
            vec![
                Gm {
                    freq: 5.6569,
                    factor: 300.0,
                    tol: tsys,
                },
                NoPm,
                Sm {
                    sm: 0.9917,
                    freq: 2.3171,
                    tol: tsys_all,
                },
            ],
        ),
        // test_phase_crossover_frequencies: 2/(s³+3s²+3s+1): omega [1.732, 0.], gain [-0.25, 2.].
        // Exact: GM 4 at tan(π/3) = √3.
        (
            "pc_pcf_2_over_s_plus_1_cubed",
            PC_MARGIN,
            vec![
                Gm {
                    freq: 1.732,
                    factor: 4.0,
                    tol: pcf,
                },
                PositiveCrossing {
                    freq: 0.0,
                    tol: pcf,
                },
            ],
        ),
        // test_phase_crossover_frequencies: 200/(s³+21s²+20s): omega [4.47213595, 0],
        // gain [-0.47619048, inf]. Exact: GM 2.1 at √20.
        (
            "pc_pcf_200",
            PC_MARGIN,
            vec![Gm {
                freq: 4.47213595,
                factor: 1.0 / 0.47619048,
                tol: pcf,
            }],
        ),
        // test_mag_phase_omega (gh-58): 15/(s³+6s²+11s+6); the peer compares two of
        // its own methods (no expected values). Exact: GM 4 at √11.
        (
            "pc_gh58",
            PC_MARGIN,
            vec![Gm {
                freq: 11f64.sqrt(),
                factor: 4.0,
                tol: np(1e-12),
            }],
        ),
        // test_zmore_margin, typem1 (s/(s+1)), K = 2, atol 1.5e-3: (inf, -120.0007, nan, 0.5774).
        // Exact: PM −120° at 1/√3; the peer's −120.0007 is imprecise.
        (
            "pc_zmore_typem1_k2",
            PC_MARGIN,
            vec![
                NoGm,
                Pm {
                    freq: 0.5774,
                    deg: -120.0007,
                    tol: np(1.5e-3),
                },
                Imprecise {
                    what: "phase margin",
                    peer: -120.0007,
                    exact: -120.0,
                    at_least: 5e-6,
                },
            ],
        ),
        // test_zmore_margin, type0 (1/(s+1)³), K = 0.8, atol 1.5e-3: (10.0014, inf, 1.7322, nan).
        // Exact: GM 10 at √3; the peer's 10.0014 is imprecise.
        (
            "pc_zmore_type0_k0.8",
            PC_MARGIN,
            vec![
                Gm {
                    freq: 1.7322,
                    factor: 10.0014,
                    tol: np(1.5e-3),
                },
                NoPm,
                Imprecise {
                    what: "gain margin",
                    peer: 10.0014,
                    exact: 10.0,
                    at_least: 1e-4,
                },
            ],
        ),
        // test_zmore_margin, type0, K = 2, atol 1e-2: (4.000, 67.6058, 1.7322, 0.7663).
        // Exact: GM 4 at √3; PM 180° − 3·atan(w) at w = √(2^{2/3} − 1): the peer's 67.6058
        // is imprecise (67.5981).
        (
            "pc_zmore_type0_k2",
            PC_MARGIN,
            vec![
                Gm {
                    freq: 1.7322,
                    factor: 4.0,
                    tol: np(1e-2),
                },
                Pm {
                    freq: 0.7663,
                    deg: 67.6058,
                    tol: np(1e-2),
                },
                Imprecise {
                    what: "phase margin",
                    peer: 67.6058,
                    exact: 180.0 - 3.0 * (2f64.powf(2.0 / 3.0) - 1.0).sqrt().atan().to_degrees(),
                    at_least: 1e-4,
                },
            ],
        ),
        // test_zmore_margin, type1 ((s+0.1)/(s(s+1))), atol 1e-4: (Inf, 144.9032, NaN, 0.3162).
        (
            "pc_zmore_type1",
            PC_MARGIN,
            vec![
                NoGm,
                Pm {
                    freq: 0.3162,
                    deg: 144.9032,
                    tol: np(1e-4),
                },
            ],
        ),
        // test_zmore_margin, type2 ((s+0.1)/(s²(s+1))), atol 1e-4: (Inf, 44.4594, NaN, 0.7907).
        // (The peer notes MATLAB says GM 0 here; the closed loop s³+s²+ks+0.1k is stable
        // for every k > 0, so there is no gain margin on either side.)
        (
            "pc_zmore_type2",
            PC_MARGIN,
            vec![
                NoGm,
                Pm {
                    freq: 0.7907,
                    deg: 44.4594,
                    tol: np(1e-4),
                },
            ],
        ),
        // test_zmore_margin, type3 ((s+0.1)²/(s³(s+1))), atol 1.5e-3: (0.0626, 37.1748, 0.1119, 0.7951).
        // Exact: GM 1/16 at √(0.0125) (the lower margin).
        (
            "pc_zmore_type3",
            PC_MARGIN,
            vec![
                Gm {
                    freq: 0.1119,
                    factor: 0.0626,
                    tol: np(1.5e-3),
                },
                Pm {
                    freq: 0.7951,
                    deg: 37.1748,
                    tol: np(1.5e-3),
                },
            ],
        ),
        // test_zmore_margin, example21, K = 1, atol 1e-2: (0.0100, -14.5640, 0, 0.0022);
        // test_zmore_stability_margins (returnall, rtol 1e-3, atol 1e-3):
        // gm [0.01, 179.2931, 2.2798e+4, 1.5946e+07, 7.2477e+08] at [0, 0.0243, 0.4385, 6.8640, 84.9323],
        // pm [-14.5640] at [0.0022]. Exact: GM 0.01 at ω = 0 (L(0) = −100).
        (
            "pc_zmore_example21_k1",
            PC_MARGIN,
            vec![
                Gm {
                    freq: 0.0,
                    factor: 0.0100,
                    tol: np(1e-2),
                },
                Pm {
                    freq: 0.0022,
                    deg: -14.5640,
                    tol: np(1e-2),
                },
                Gm {
                    freq: 0.0243,
                    factor: 179.2931,
                    tol: Tol::Numpy {
                        rtol: 1e-3,
                        atol: 1e-3,
                    },
                },
                Gm {
                    freq: 0.4385,
                    factor: 2.2798e4,
                    tol: Tol::Numpy {
                        rtol: 1e-3,
                        atol: 1e-3,
                    },
                },
                Gm {
                    freq: 6.8640,
                    factor: 1.5946e7,
                    tol: Tol::Numpy {
                        rtol: 1e-3,
                        atol: 1e-3,
                    },
                },
                Gm {
                    freq: 84.9323,
                    factor: 7.2477e8,
                    tol: Tol::Numpy {
                        rtol: 1e-3,
                        atol: 1e-3,
                    },
                },
                PmCount(1),
            ],
        ),
        // test_zmore_margin, example21, K = 1000, atol 1e-2: (0.1793, 22.5215, 0.0243, 0.0630).
        (
            "pc_zmore_example21_k1000",
            PC_MARGIN,
            vec![
                Gm {
                    freq: 0.0243,
                    factor: 0.1793,
                    tol: np(1e-2),
                },
                Pm {
                    freq: 0.0630,
                    deg: 22.5215,
                    tol: np(1e-2),
                },
            ],
        ),
        // test_zmore_margin, example21, K = 5000, atol 1.5e-3: (4.5596, 21.2101, 0.4385, 0.1868).
        (
            "pc_zmore_example21_k5000",
            PC_MARGIN,
            vec![
                Gm {
                    freq: 0.4385,
                    factor: 4.5596,
                    tol: np(1.5e-3),
                },
                Pm {
                    freq: 0.1868,
                    deg: 21.2101,
                    tol: np(1.5e-3),
                },
            ],
        ),
        // fixture tsys_zmoresystems: the rest of its "cornucopia of tricky systems"
        // (Bavafi-Toosi 2015), which the peer has no expected values for yet ("TODO").
        ("pc_zmore_example22", PC_MARGIN, vec![]),
        ("pc_zmore_example23", PC_MARGIN, vec![]),
        ("pc_zmore_example24", PC_MARGIN, vec![]),
        // s/(s²+2s+2)⁴ as one tf: a root of multiplicity 4.
        ("pc_zmore_example25a", PC_MARGIN, vec![]),
        ("pc_zmore_example25b", PC_MARGIN, vec![]),
        ("pc_zmore_example26a", PC_MARGIN, vec![]),
        ("pc_zmore_example26b", PC_MARGIN, vec![]),
        // nyquist_test.py, test_nyquist_basic: "previously identified bug ... an open loop
        // pole at -0.06 and a closed loop pole at 0.06": closed loop unstable.
        ("pc_nyq_basic_ss5", PC_NYQ, vec![Stable(false)]),
        // test_nyquist_basic, "Unstable system": tf([10], [1, 2, 2, 1]), assert _Z(sys) > 0.
        ("pc_nyq_basic_unstable", PC_NYQ, vec![Stable(false)]),
        // test_nyquist_basic: poles at the origin, 1/((s²+3s+2)s) (_Z == N + P).
        ("pc_nyq_basic_integrator", PC_NYQ, vec![]),
        // test_nyquist_basic: poles on the imaginary axis, 1/((s²+3s+2)(s²+1)).
        ("pc_nyq_basic_imag_poles", PC_NYQ, vec![]),
        // test_nyquist_basic: poles at the origin and on the axis, 1/((s²+3s+2)(s²+1)s).
        ("pc_nyq_basic_origin_and_imag", PC_NYQ, vec![]),
        // test_nyquist_fbs_examples, FBS2e Fig. 10.4: 1.4e^{−s}/(s+1)² (the peer uses a
        // 4th-order Padé; here the exact delay).
        ("pc_nyq_fbs_10_4_delay", PC_NYQ, vec![]),
        // test_nyquist_fbs_examples: 1/(s+0.6)³ (one tf, a triple root).
        // Exact: GM 8·0.6³ = 1.728 at 0.6·√3.
        (
            "pc_nyq_fbs_10_4_cubic",
            PC_NYQ,
            vec![Gm {
                freq: 0.6 * 3f64.sqrt(),
                factor: 1.728,
                tol: np(1e-12),
            }],
        ),
        // test_nyquist_fbs_examples, Fig. 10.6: 1/(s(s+1)²). Exact: GM 2 at 1.
        (
            "pc_nyq_fbs_10_6",
            PC_NYQ,
            vec![Gm {
                freq: 1.0,
                factor: 2.0,
                tol: np(1e-12),
            }],
        ),
        // test_nyquist_fbs_examples, Fig. 10.10: 3(s+6)²/(s(s+1)²).
        ("pc_nyq_fbs_10_10", PC_NYQ, vec![]),
        // test_nyquist_encirclements, Example 14.14 (cart-pendulum with friction):
        // the peer's plot titles say "Stable system" for sys and "Unstable system" for 3·sys.
        ("pc_nyq_cart_pendulum", PC_NYQ, vec![Stable(true)]),
        ("pc_nyq_cart_pendulum_x3", PC_NYQ, vec![Stable(false)]),
        // test_nyquist_encirclements: "System with pole at the origin", tf([3], [1, 2, 2, 1, 0]).
        ("pc_nyq_origin_pole", PC_NYQ, vec![]),
        // test_nyquist_encirclements: 1/(s²+s+1).
        ("pc_nyq_second_order", PC_NYQ, vec![]),
        // test_nyquist_indent_im: tf([1, 1], [1, 0, 1]) (poles on the axis at ±j).
        ("pc_nyq_indent_im", PC_NYQ, vec![]),
        // test_nyquist_indent_near_imaginary_axis: tf([1, 11, 10], [0.01, 1, 0.01, 1]).
        ("pc_nyq_near_imag_axis", PC_NYQ, vec![]),
        // test_no_indent_pole: the double lag compensator ((1 + 5/s)/(1 + 0.5/s))².
        ("pc_nyq_double_lag", PC_NYQ, vec![]),
        // test_nyquist_rescale: 2/((s+1)s²).
        ("pc_nyq_rescale", PC_NYQ, vec![]),
        // test_nyquist_indent_near_imaginary_axis / test_nyquist_legacy's lightly damped
        // variant of Fig. 10.10: 3(s+6)²/(s(s²+1e-4 s+1)).
        ("pc_nyq_fbs_10_10_damped", PC_NYQ, vec![]),
        // test_analysis.jl, "## MARGIN ##", issue 1045 (margin needs negative frequencies):
        // wgm ≈ [0.0, 1.2311038829891778], gm ≈ [0.8733647564616344, 2.005125180939021], atol 1e-3.
        (
            "csj_issue1045_ss",
            CSJ,
            vec![
                Gm {
                    freq: 0.0,
                    factor: 0.8733647564616344,
                    tol: jl_atol(1e-3),
                },
                Gm {
                    freq: 1.2311038829891778,
                    factor: 2.005125180939021,
                    tol: jl_atol(1e-3),
                },
            ],
        ),
        // test_analysis.jl: P = tf(1,[1.0, 1]): gₘ == Inf, ϕₘ == Inf; and
        // delaymargin(tf(0.1, [1, 1])) == Inf (case csj_delaymargin_inf).
        ("csj_first_order", CSJ, vec![NoGm, NoPm]),
        // test_analysis.jl: P = tf(1,[1.0, 1, 0]): gₘ == Inf, ϕₘ ≥ 50,
        // ωϕₘ ≈ 0.7871132039227572 (rtol √ε). The peer's frequency comes from
        // interpolation on its 100-point grid and is imprecise: the exact crossover is
        // √((√5 − 1)/2) = 0.78615137775742. "## Delay margin": P·delay(dm) passes
        // through −1 (atol 1e-3).
        (
            "csj_integrator_lag",
            CSJ,
            vec![
                NoGm,
                PmAtLeast {
                    freq: ((5f64.sqrt() - 1.0) / 2.0).sqrt(),
                    deg: 50.0,
                    tol: JL,
                },
                Imprecise {
                    what: "gain crossover ωϕₘ",
                    peer: 0.7871132039227572,
                    exact: ((5f64.sqrt() - 1.0) / 2.0).sqrt(),
                    at_least: 1e-3,
                },
                DelayMarginDefinition { atol: 1e-3 },
            ],
        ),
        // test_analysis.jl: P = 100 DemoSystems.double_mass_model() * tf(1, [0.002, 1]):
        // size(ϕₘ[1]) == (3,), delaymargin(P) ≈ 0.03743336128009814 atol 1e-6.
        (
            "csj_double_mass",
            CSJ,
            vec![
                PmCount(3),
                DelayMargin {
                    dm: 0.03743336128009814,
                    tol: jl_atol(1e-6),
                },
                DelayMarginDefinition { atol: 1e-3 },
            ],
        ),
        ("csj_delaymargin_inf", CSJ, vec![NoPm]),
        // test_analysis.jl, issue 941: L = C G H e^{−s}: imag(L(jω_gm)) ≈ 0 atol 1e-6 and
        // inv(−real(L)) ≈ gm atol 1e-6 (a mode with ζ ≈ 9.4e-4 at 16 rad/s and a delay).
        ("csj_issue941", CSJ, vec![GmDefinition { atol: 1e-6 }]),
        // test_analysis.jl, issue 961: margin(50P), P = tf(1,[5, 10.25, 6.25, 1]):
        // pm ≈ -35.1 rtol 1e-2 (closed loop unstable).
        (
            "csj_issue961",
            CSJ,
            vec![Pm {
                freq: f64::NAN,
                deg: -35.1,
                tol: Tol::Julia {
                    rtol: 1e-2,
                    atol: 0.0,
                },
            }],
        ),
        // test_analysis.jl, the reddit "tricky case": margin(OL; full=true) ϕₘ ≈ -320
        // rtol 1e-2 (unwrapped; waterbed wraps into (−180°, 180°], the same angle
        // modulo 360°), and at every phase crossover mod(angle L, 360) − 180 ≈ 0 atol 0.1.
        (
            "csj_reddit_tricky",
            CSJ,
            vec![
                Pm {
                    freq: f64::NAN,
                    deg: -320.0,
                    tol: Tol::Julia {
                        rtol: 1e-2,
                        atol: 0.0,
                    },
                },
                GmDefinition { atol: 1e-6 },
            ],
        ),
        // test_analysis.jl: controller-reduction example (18 states):
        // ωgₘ ≈ [0.9788420039794175, 21.96146912516854], gₘ ≈ [0.19398511072183675,
        // 11.886085245062574], ωϕₘ ≈ 3.484166418318219, ϕₘ ≈ 50.783187269018754 (rtol √ε).
        // The peer's values are imprecise (its margins are interpolated on a frequency
        // grid): exactly (peers.json; also |L| = 1 to 4e-16 by direct evaluation of
        // C(jωI − A)⁻¹B) GM 0.19393629693478623 at 0.9787123871775932 and
        // 11.882924806301116 at 21.958472756828808, PM 50.781183985461915° at
        // 3.4833800272600186 — 4e-5 to 3e-4 away. Tested against the exact values.
        (
            "csj_controller_reduction_ss18",
            CSJ,
            vec![
                Imprecise {
                    what: "ωgₘ[1]",
                    peer: 0.9788420039794175,
                    exact: 0.9787123871775932,
                    at_least: 1e-4,
                },
                Imprecise {
                    what: "gₘ[1]",
                    peer: 0.19398511072183675,
                    exact: 0.19393629693478623,
                    at_least: 1e-4,
                },
                Imprecise {
                    what: "ωgₘ[2]",
                    peer: 21.96146912516854,
                    exact: 21.958472756828808,
                    at_least: 1e-4,
                },
                Imprecise {
                    what: "gₘ[2]",
                    peer: 11.886085245062574,
                    exact: 11.882924806301116,
                    at_least: 1e-4,
                },
                Imprecise {
                    what: "ωϕₘ",
                    peer: 3.484166418318219,
                    exact: 3.4833800272600186,
                    at_least: 1e-4,
                },
                Imprecise {
                    what: "ϕₘ",
                    peer: 50.783187269018754,
                    exact: 50.781183985461915,
                    at_least: 1e-5,
                },
                PmCount(1),
            ],
        ),
        // test_analysis.jl: "System with RHP poles and zeros but stable in closed loop":
        // ϕₘ ≈ 27.406506322937503 (rtol √ε). Imprecise (grid interpolation): exactly
        // 27.408749879051452° at 7.813233277933954 rad/s (|L| = 1 to 7e-16 directly).
        (
            "csj_rhp_poles_zeros_ss6",
            CSJ,
            vec![
                Pm {
                    freq: f64::NAN,
                    deg: 27.408749879051452,
                    tol: JL,
                },
                Imprecise {
                    what: "ϕₘ",
                    peer: 27.406506322937503,
                    exact: 27.408749879051452,
                    at_least: 5e-5,
                },
                Stable(true),
            ],
        ),
        // test_analysis.jl, "Test isunstable": tf(1, [1,0,0]) (double integrator). As a
        // loop, its closed loop s² + 1 is marginal: not stable, M_s infinite.
        ("csj_double_integrator", CSJ, vec![Stable(false)]),
        // isunstable(zpk([1], [im, im, -im, -im], 1)), "Repeated pole on imaginary axis":
        // as a loop the closed loop s⁴ + 2s² + s has a pole at 0.
        ("csj_repeated_imag_poles", CSJ, vec![Stable(false)]),
        // !isunstable(zpk([1], [im+1e-8im, im, -im-1e-8im, -im], 1)), "Almost repeated pole".
        ("csj_almost_repeated_imag_poles", CSJ, vec![]),
        // inst/margin.m, %!test: sysc = tf ([24], [1, 6, 11, 6]); expected
        // [2.50, 35.43, 3.32, 2.06] to 1e-2 (gamma, phi, w_gamma, w_phi).
        // Exact: GM 2.5 at √11 = 3.3166; the peer's 3.32 is imprecise (at its 1e-2).
        (
            "oct_margin_sysc",
            OCT,
            vec![
                Gm {
                    freq: 3.32,
                    factor: 2.50,
                    tol: Tol::Octave(1e-2),
                },
                Pm {
                    freq: 2.06,
                    deg: 35.43,
                    tol: Tol::Octave(1e-2),
                },
                Imprecise {
                    what: "w_gamma",
                    peer: 3.32,
                    exact: 11f64.sqrt(),
                    at_least: 1e-3,
                },
            ],
        ),
        // inst/VLFamp.m demo: L = TFopen/10 (AD797 op-amp model; frequencies up to
        // 4.3e6). The demo's text says "The plot indicates a phase margin of less than
        // 3 degrees"; the model as written has one gain crossover at 1.34e7 rad/s with
        // PM 76.47° exactly (relative degree 1), so the text does not describe this
        // model (it mixes Hz and rad/s): tested against the exact value only.
        (
            "oct_vlfamp",
            OCT,
            vec![Imprecise {
                what: "phase margin (demo text: < 3°)",
                peer: 3.0,
                exact: 76.47340537265136,
                at_least: 0.5,
            }],
        ),
        // inst/optiPID.m: margin (P) of P = 1/((s²+s+1)(s+1)⁴) as one tf (no expected
        // values upstream; the A/H PID rule uses gamma and w_gamma).
        ("oct_optipid_plant", OCT, vec![]),
    ]
}

fn rel(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else {
        (a - b).abs() / a.abs().max(b.abs())
    }
}

/// Degrees wrapped into (−180°, 180°].
fn wrap_deg(d: f64) -> f64 {
    let mut x = d.rem_euclid(360.0);
    if x > 180.0 {
        x -= 360.0;
    }
    x
}

/// Nearest entry of `freqs` to `w` by relative distance (w = 0 only matches 0).
fn nearest(freqs: &[f64], w: f64) -> Option<(usize, f64)> {
    freqs
        .iter()
        .enumerate()
        .map(|(i, &f)| {
            let d = match (w == 0.0, f == 0.0) {
                (true, true) => 0.0,
                (true, false) | (false, true) => f64::INFINITY,
                _ => rel(f, w),
            };
            (i, d)
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

#[derive(Default, Debug)]
struct MaxErr {
    gm_freq: f64,
    gm_factor: f64,
    pm_freq: f64,
    pm_deg: f64,
    ms: f64,
}

/// Our report against the exact values; the problems found.
/// κ = 1/|d ln|L| / d ln ω| at ω (central difference, step 1e-4 relative).
fn crossover_condition(l: &OpenLoop, w: f64) -> f64 {
    let h = 1e-4;
    let ln_mag = |w: f64| l.response(w).norm().ln();
    let slope = (ln_mag(w * (1.0 + h)) - ln_mag(w * (1.0 - h))) / (2.0 * h);
    1.0 / slope.abs()
}

fn check_exact(x: &Exact, r: &AnalysisReport, l: &OpenLoop, e: &mut MaxErr) -> Vec<String> {
    let mut bad = Vec::new();
    let delayed = r.delay > 0.0;
    if r.closed_loop_stable != x.closed_loop_stable {
        bad.push(format!(
            "closed_loop_stable is {} but the exact verdict is {} ({} closed-loop poles with Re ≥ 0{})",
            r.closed_loop_stable,
            x.closed_loop_stable,
            x.closed_loop_rhp,
            if x.marginal { ", one on the imaginary axis" } else { "" }
        ));
    }
    if !delayed && !x.marginal {
        let ours_rhp = r.closed_loop_poles.iter().filter(|p| p[0] >= 0.0).count();
        if ours_rhp != x.closed_loop_rhp {
            bad.push(format!(
                "{ours_rhp} of our closed-loop poles have Re ≥ 0, exactly {} do",
                x.closed_loop_rhp
            ));
        }
    }
    if r.open_loop_unstable_poles.len() != x.open_loop_rhp {
        bad.push(format!(
            "{} open-loop unstable poles reported, exactly {}: {:?}",
            r.open_loop_unstable_poles.len(),
            x.open_loop_rhp,
            r.open_loop_unstable_poles
        ));
    }
    // Gain margins. 1/s² is real and negative on the whole axis (Im L ≡ 0):
    // no isolated phase crossover to compare.
    let degenerate_pc = x.name == "csj_double_integrator";
    let ours: Vec<f64> = r.gain_margins.iter().map(|m| m.freq).collect();
    let mut used = vec![false; ours.len()];
    for g in &x.gain_margins {
        match nearest(&ours, g.freq).filter(|&(_, d)| d <= RTOL) {
            Some((i, d)) => {
                used[i] = true;
                let m = &r.gain_margins[i];
                let de = rel(m.factor, g.factor);
                e.gm_freq = e.gm_freq.max(d);
                e.gm_factor = e.gm_factor.max(de);
                if de > RTOL {
                    bad.push(format!(
                        "gain margin at ω = {}: factor {} but exactly {} (rel {de:.1e})",
                        g.freq, m.factor, g.factor
                    ));
                }
            }
            None if delayed && g.factor > DELAY_GM_FACTOR_SEARCHED => {}
            None => bad.push(format!(
                "phase crossover at ω = {} (GM factor {}) missing; ours at {:?}",
                g.freq, g.factor, ours
            )),
        }
    }
    for (m, _) in r.gain_margins.iter().zip(&used).filter(|(_, u)| !**u) {
        if degenerate_pc || (delayed && m.factor > DELAY_GM_FACTOR_SEARCHED) {
            // Beyond what the exact file lists for delayed loops.
            continue;
        }
        bad.push(format!(
            "reported gain margin {} at ω = {} is not an exact phase crossover",
            m.factor, m.freq
        ));
    }
    // Phase margins.
    let ours: Vec<f64> = r.phase_margins.iter().map(|m| m.freq).collect();
    let mut used = vec![false; ours.len()];
    for p in &x.phase_margins {
        // A gain crossover where |L| is nearly tangent to 1 is determined by
        // binary64 data only to ε·κ, κ = 1/|d ln|L| / d ln ω| (one rounding
        // of |L| moves it by that much): the tolerance is RTOL or 16·ε·κ.
        let tol = RTOL.max(16.0 * f64::EPSILON * crossover_condition(l, p.freq));
        match nearest(&ours, p.freq).filter(|&(_, d)| d <= tol) {
            Some((i, d)) => {
                used[i] = true;
                let m = &r.phase_margins[i];
                let dd = wrap_deg(m.deg - p.deg).abs();
                e.pm_freq = e.pm_freq.max(d);
                e.pm_deg = e.pm_deg.max(dd);
                if dd > PM_ATOL_DEG {
                    bad.push(format!(
                        "phase margin at ω = {}: {}° but exactly {}° (diff {dd:.1e}°)",
                        p.freq, m.deg, p.deg
                    ));
                }
            }
            None => bad.push(format!(
                "gain crossover at ω = {} (PM {}°) missing; ours at {:?}",
                p.freq, p.deg, ours
            )),
        }
    }
    for (m, _) in r.phase_margins.iter().zip(&used).filter(|(_, u)| !**u) {
        bad.push(format!(
            "reported phase margin {}° at ω = {} is not an exact gain crossover",
            m.deg, m.freq
        ));
    }
    // Peak sensitivity (meaningful for stable and marginal loops).
    if x.marginal {
        if r.ms.is_finite() {
            bad.push(format!(
                "marginal loop (closed-loop pole on the axis): M_s must be infinite, got {}",
                r.ms
            ));
        }
    } else if x.closed_loop_stable {
        if let Some(ms) = x.ms {
            let d = rel(r.ms, ms);
            e.ms = e.ms.max(d);
            if d > MS_RTOL {
                bad.push(format!(
                    "M_s {} at {:?} but exactly {ms} at {:?} (rel {d:.1e})",
                    r.ms, r.ms_freq, x.ms_freq
                ));
            }
        }
    }
    bad
}

/// The critical (smallest) delay margin of ours.
fn critical_delay(r: &AnalysisReport) -> Option<f64> {
    r.phase_margins
        .iter()
        .map(|m| m.delay_margin)
        .min_by(|a, b| a.total_cmp(b))
}

/// Our report against one expectation of the peer; a problem if any.
fn check_peer(p: &Peer, x: &Exact, r: &AnalysisReport, l: &OpenLoop) -> Option<String> {
    let gm_freqs: Vec<f64> = r.gain_margins.iter().map(|m| m.freq).collect();
    match *p {
        Gm { freq, factor, tol } => {
            let i = if freq == 0.0 {
                gm_freqs.iter().position(|&f| f == 0.0)
            } else {
                nearest(&gm_freqs, freq).map(|(i, _)| i)
            };
            match i {
                Some(i) if tol.ok(r.gain_margins[i].freq, freq) && tol.ok(r.gain_margins[i].factor, factor) => None,
                Some(i) => Some(format!(
                    "peer: GM {factor} at ω = {freq} ({tol:?}); ours nearest {} at ω = {}",
                    r.gain_margins[i].factor, r.gain_margins[i].freq
                )),
                None => Some(format!("peer: GM {factor} at ω = {freq}; we report no gain margin")),
            }
        }
        PositiveCrossing { freq, tol } => r
            .gain_margins
            .iter()
            .find(|m| tol.ok(m.freq, freq))
            .map(|m| format!("peer: L(jω) > 0 at ω = {freq}, not a gain margin; we report {} there", m.factor)),
        Pm { freq, deg, tol } => {
            let pm = if freq.is_nan() {
                // The peer's single margin: the critical one.
                r.phase_margins.iter().find(|m| m.critical)
            } else {
                let f: Vec<f64> = r.phase_margins.iter().map(|m| m.freq).collect();
                nearest(&f, freq).map(|(i, _)| &r.phase_margins[i])
            };
            match pm {
                None => Some(format!("peer: PM {deg}° at ω = {freq}; we report no phase margin")),
                Some(m) => {
                    // Compare modulo 360°: ours brought next to the peer's value.
                    let ours_unwrapped = deg + wrap_deg(m.deg - deg);
                    let freq_ok = freq.is_nan() || tol.ok(m.freq, freq);
                    if freq_ok && tol.ok(ours_unwrapped, deg) {
                        None
                    } else {
                        Some(format!("peer: PM {deg}° at ω = {freq} ({tol:?}); ours {}° at ω = {}", m.deg, m.freq))
                    }
                }
            }
        }
        PmAtLeast { freq, deg, tol } => {
            let ok = r.phase_margins.len() == 1
                && r.phase_margins[0].deg >= deg
                && tol.ok(r.phase_margins[0].freq, freq);
            (!ok).then(|| format!("peer: one PM ≥ {deg}° at ω = {freq}; ours {:?}", pms(r)))
        }
        NoGm => (!r.gain_margins.is_empty()).then(|| format!("peer: gm = inf; we report {:?}", gms(r))),
        NoPm => (!r.phase_margins.is_empty()).then(|| format!("peer: pm = inf; we report {:?}", pms(r))),
        PmCount(n) => (r.phase_margins.len() != n)
            .then(|| format!("peer: {n} gain crossovers; we report {:?}", pms(r))),
        Sm { sm, freq, tol } => {
            let ours = 1.0 / r.ms;
            let ok = tol.ok(ours, sm) && r.ms_freq.is_some_and(|w| tol.ok(w, freq));
            (!ok).then(|| format!("peer: sm {sm} at ω = {freq} ({tol:?}); ours 1/M_s = {ours} at {:?}", r.ms_freq))
        }
        DelayMargin { dm, tol } => match critical_delay(r) {
            Some(d) if tol.ok(d, dm) => None,
            d => Some(format!("peer: delay margin {dm} ({tol:?}); ours {d:?}")),
        },
        GmDefinition { atol } => r.gain_margins.iter().find_map(|m| {
            let v = l.response(m.freq);
            let ok = v.im.abs() <= atol && (1.0 / -v.re - m.factor).abs() <= atol * m.factor.max(1.0);
            (!ok).then(|| format!("peer: at our phase crossover ω = {} L = {v}, factor {}", m.freq, m.factor))
        }),
        DelayMarginDefinition { atol } => r.phase_margins.iter().find_map(|m| {
            let v = l.response(m.freq) * num_complex::Complex64::from_polar(1.0, -m.freq * m.delay_margin);
            let d = (v + 1.0).norm();
            (d > atol).then(|| {
                format!("peer: L·e^(−jω·dm) at ω = {} with dm = {} is {v}, |1 + ·| = {d:.2e}", m.freq, m.delay_margin)
            })
        }),
        Stable(want) => (r.closed_loop_stable != want || x.closed_loop_stable != want).then(|| {
            format!(
                "peer: closed loop {}; ours {}, exact {}",
                verdict(want),
                verdict(r.closed_loop_stable),
                verdict(x.closed_loop_stable)
            )
        }),
        Imprecise { what, peer, exact, at_least } => (rel(peer, exact) < at_least).then(|| {
            format!("the peer's {what} {peer} is said to be imprecise but is within {at_least:e} of the exact {exact}")
        }),
    }
}

fn verdict(stable: bool) -> &'static str {
    if stable {
        "stable"
    } else {
        "unstable"
    }
}

fn gms(r: &AnalysisReport) -> Vec<(f64, f64)> {
    r.gain_margins.iter().map(|m| (m.freq, m.factor)).collect()
}

fn pms(r: &AnalysisReport) -> Vec<(f64, f64)> {
    r.phase_margins.iter().map(|m| (m.freq, m.deg)).collect()
}

fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<String>()
        .cloned()
        .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_else(|| "non-string panic".into())
}

/// Runs every case of one source; fails listing all the failing cases.
fn run_source(source_prefix: &str, min_cases: usize) {
    run_cases(source_prefix, min_cases, |_, s| {
        s.starts_with(source_prefix)
    });
}

fn run_cases(source_prefix: &str, min_cases: usize, wanted: impl Fn(&str, &str) -> bool) {
    let golden: Golden = serde_json::from_str(GOLDEN).expect("tests/golden/peers.json parses");
    let by_name: BTreeMap<&str, &Exact> =
        golden.cases.iter().map(|c| (c.name.as_str(), c)).collect();
    let cases = peer_cases();
    // The two lists must describe the same loops.
    for c in &golden.cases {
        assert!(
            cases.iter().any(|(n, _, _)| *n == c.name),
            "{} is in peers.json but has no entry (source, expectations) in tests/peers.rs",
            c.name
        );
    }
    let mut e = MaxErr::default();
    let mut failures = Vec::new();
    let (mut n, mut n_peer, mut n_exact_checks) = (0, 0, 0);
    for (name, source, expect) in cases.iter().filter(|(n, s, _)| wanted(n, s)) {
        let x: &Exact = by_name.get(name).unwrap_or_else(|| {
            panic!("{name} ({source}) missing from tests/golden/peers.json: regenerate it")
        });
        n += 1;
        n_peer += expect.len();
        n_exact_checks += 2 + x.gain_margins.len() + x.phase_margins.len();
        let res = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            let l = x
                .spec
                .to_open_loop("loop")
                .map_err(|err| format!("loop rejected: {err}"))?;
            let r = analyze(&l, &AnalysisOptions::default())
                .map_err(|err| format!("analysis failed: {err}"))?;
            let mut bad: Vec<String> = check_exact(x, &r, &l, &mut e)
                .into_iter()
                .map(|b| format!("[exact] {b}"))
                .collect();
            bad.extend(expect.iter().filter_map(|p| check_peer(p, x, &r, &l)));
            Ok::<_, String>(bad)
        }));
        let mut bad = match res {
            Ok(Ok(b)) => b,
            Ok(Err(why)) => vec![why],
            Err(p) => vec![format!("PANIC: {}", panic_text(&*p))],
        };
        if !bad.is_empty() {
            let more = bad.len().saturating_sub(8);
            bad.truncate(8);
            if more > 0 {
                bad.push(format!("... and {more} more"));
            }
            failures.push(format!("{name} ({source}):\n    {}", bad.join("\n    ")));
        }
    }
    eprintln!(
        "{source_prefix}: {n} loops, {} agree with the exact values and the peer; \
         {n_exact_checks} exact and {n_peer} peer checks; max errors {e:?}",
        n - failures.len()
    );
    assert!(n >= min_cases, "only {n} cases from {source_prefix}");
    assert!(
        failures.is_empty(),
        "{} of {n} {source_prefix} loops fail:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn python_control_margin_test() {
    run_source("python-control control/tests/margin_test.py", 25);
}

#[test]
fn python_control_nyquist_test() {
    run_source("python-control control/tests/nyquist_test.py", 15);
}

#[test]
fn controlsystems_jl_test_analysis() {
    run_source("ControlSystems.jl", 8);
}

#[test]
fn octave_control_margin() {
    run_source("gnu-octave/pkg-control", 3);
}

/// The exact file itself is consistent with the closed forms the cases cite
/// (a check of the generator, independent of waterbed).
#[test]
fn golden_file_matches_closed_forms() {
    let golden: Golden = serde_json::from_str(GOLDEN).expect("peers.json parses");
    let get = |n: &str| {
        golden
            .cases
            .iter()
            .find(|c| c.name == n)
            .unwrap_or_else(|| panic!("{n}"))
    };
    let gm = |n: &str| (get(n).gain_margins[0].freq, get(n).gain_margins[0].factor);
    let close = |a: (f64, f64), b: (f64, f64)| rel(a.0, b.0) < 1e-14 && rel(a.1, b.1) < 1e-14;
    assert!(close(gm("pc_tsys_2"), (3f64.sqrt(), 2.0)));
    assert!(close(gm("pc_tsys_7"), (32f64.sqrt(), 300.0)));
    assert!(close(
        gm("pc_pcf_2_over_s_plus_1_cubed"),
        (3f64.sqrt(), 4.0)
    ));
    assert!(close(gm("pc_pcf_200"), (20f64.sqrt(), 2.1)));
    assert!(close(gm("pc_gh58"), (11f64.sqrt(), 4.0)));
    assert!(close(gm("oct_margin_sysc"), (11f64.sqrt(), 2.5)));
    assert!(close(gm("pc_nyq_fbs_10_6"), (1.0, 2.0)));
    assert!(close(
        gm("pc_nyq_fbs_10_4_cubic"),
        (0.6 * 3f64.sqrt(), 1.728)
    ));
    let pm = &get("pc_zmore_typem1_k2").phase_margins[0];
    assert!(rel(pm.freq, 1.0 / 3f64.sqrt()) < 1e-14 && (pm.deg + 120.0).abs() < 1e-12);
    let pm = &get("csj_integrator_lag").phase_margins[0];
    let wc = ((5f64.sqrt() - 1.0) / 2.0).sqrt();
    assert!(rel(pm.freq, wc) < 1e-14 && (pm.deg - (90.0 - wc.atan().to_degrees())).abs() < 1e-12);
    assert!(get("csj_double_integrator").marginal);
    assert!(get("csj_repeated_imag_poles").marginal);
}
