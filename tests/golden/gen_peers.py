#!/usr/bin/env python3
"""Exact reference values for tests/peers.rs (peers' margin and stability suites).

Regenerate with (from the crate root):

    pip install mpmath numpy
    python3 tests/golden/gen_peers.py

which writes tests/golden/peers.json. Deterministic (no randomness, no clock).
The Rust test embeds the JSON, so no Python is needed at test time.

The loops are the ones of the peers' test suites (python-control,
ControlSystems.jl, Octave's control package); tests/peers.rs cites the source
file and test of each case beside the peer's own expected values. The loop
in the JSON, with its binary64 coefficients exactly as written, is the
ground truth: everything below is computed from those coefficients in
80-digit arithmetic (mpmath), independently of waterbed:

  * the rational part N(s)/D(s) is multiplied out exactly (80 digits hold
    the products of the binary64 inputs without rounding in practice); a
    state-space block is turned into N/D by the Faddeev-LeVerrier recursion;
  * phase crossovers (Im L(jw) = 0, Re L < 0) of a rational loop are the real
    roots of Im[N(jw) conj D(jw)] = w Q(w^2); gain crossovers are the real
    roots of |N(jw)|^2 - |D(jw)|^2, a polynomial in w^2 (a delay does not
    change |L|). Roots by mpmath.polyroots, polished by Newton (findroot);
    with a delay, phase crossovers are the solutions of
    arg N/D (jw) - w tau = -(2k+1) pi on a fine scan, polished by findroot;
  * closed-loop stability of a rational loop: the roots of D + N; of a loop
    with a delay: the Nyquist winding of 1 + L(jw) (Z = P - winding/2pi),
    sampled adaptively; for rational loops both are computed and must agree;
  * M_s: the largest local maximum of |S(jw)| = |D|/|D + N e^{-jw tau}| on a
    dense logarithmic scan, polished by golden-section search in ln w to
    1e-30, and the limits w -> 0 and w -> inf; infinite (null) when a
    closed-loop pole is on the imaginary axis.

Output per case: gain_margins [{freq, factor}], phase_margins [{freq, deg}]
(deg = 180 + arg L wrapped into (-180, 180]), closed_loop_stable,
closed_loop_rhp (poles with Re >= 0), marginal (a closed-loop pole on the
axis to 1e-30), open_loop_rhp (Re p > 0), ms, ms_freq (null at infinity),
all as decimal strings of 20 significant digits in JSON numbers.
"""

import json
import math
import os

import mpmath as mp
import numpy as np

mp.mp.dps = 80

CASES = []


def case(name, blocks):
    CASES.append({"name": name, "loop": {"blocks": blocks}})


def tf(num, den):
    return {"tf": {"num": [float(x) for x in num], "den": [float(x) for x in den]}}


def zpk(zeros, poles, gain):
    return {"zpk": {"zeros": [[float(z.real), float(z.imag)] for z in map(complex, zeros)],
                    "poles": [[float(p.real), float(p.imag)] for p in map(complex, poles)],
                    "gain": float(gain)}}


def ss(a, b, c, d=None):
    blk = {"a": [[float(x) for x in r] for r in a], "b": [[float(x) for x in r] for r in b],
           "c": [[float(x) for x in r] for r in c]}
    if d is not None:
        blk["d"] = [[float(x) for x in r] for r in d]
    return {"ss": blk}


def delay(t):
    return {"delay": float(t)}


def conv(*ps):
    """Product of polynomials in binary64, as python-control / Octave build them."""
    out = np.array([1.0])
    for p in ps:
        out = np.polymul(out, np.array(p, dtype=float))
    return list(out)


def poly_pow(p, m):
    return conv(*([p] * m))


# --------------------------------------------------------------------------
# python-control, control/tests/margin_test.py (commit e60e5ebc, 2026-08-08)

# fixture `tsys`, used by test_stability_margins and test_margin_sys
case("pc_tsys_1", [tf([1, 2], [1, 2, 3])])
case("pc_tsys_2", [tf([1], [1, 2, 3, 4])])
case("pc_tsys_3_ss", [ss([[1., 4.], [3., 2.]], [[1.], [-4.]], [[1., 0.]], [[0.]])])
# (8.75 (4 s^2 + 0.4 s + 1)) / ((100 s + 1)(s^2 + 0.22 s + 1)) / (s^2/100 + 0.008 s + 1)
case("pc_tsys_4", [tf(conv([4, 0.4, 1], [8.75]),
                      conv([100, 1], [1, 0.22, 1], [1 / 10.**2, 2 * 0.04 / 10., 1]))])
case("pc_tsys_5", [tf([1], [1, 1])])
case("pc_tsys_6", [tf([3, 30], [1, 2])])
case("pc_tsys_7", [tf(conv([0.01], [-1, 10]), conv([1, 2], [1, 1]))])
# test_phase_crossover_frequencies (continuous cases)
case("pc_pcf_2_over_s_plus_1_cubed", [tf([2], [1, 3, 3, 1])])
case("pc_pcf_200", [tf([200.0], [1.0, 21.0, 20.0, 0.0])])
# test_mag_phase_omega (gh-58)
case("pc_gh58", [tf([15], [1, 6, 11, 6])])
# fixture tsys_zmoresystems with test_zmore_margin's gains K
S1 = [1, 0]
case("pc_zmore_typem1_k2", [tf([2, 0], [1, 1])])
case("pc_zmore_type0_k0.8", [tf([0.8], poly_pow([1, 1], 3))])
case("pc_zmore_type0_k2", [tf([2.0], poly_pow([1, 1], 3))])
case("pc_zmore_type1", [tf([1, 0.1], conv(S1, [1, 1]))])
case("pc_zmore_type2", [tf([1, 0.1], conv(S1, S1, [1, 1]))])
case("pc_zmore_type3", [tf(conv([1, 0.1], [1, 0.1]), conv(S1, S1, S1, [1, 1]))])
EX21_NUM = conv([0.002], [1, 0.02], [1, 0.05], [1, 5], [1, 10])
EX21_DEN = conv([1, -0.0005], [1, 0.0001], [1, 0.01], [1, 0.2], [1, 1], [1, 100], [1, 100])
for k in (1.0, 1000.0, 5000.0):
    case(f"pc_zmore_example21_k{int(k)}", [tf([k * c for c in EX21_NUM], EX21_DEN)])
# the rest of the fixture's "cornucopia of tricky systems" (no expected values upstream)
case("pc_zmore_example22", [tf(conv(EX21_NUM, [1, -2, 401]), EX21_DEN)])
case("pc_zmore_example23", [tf(conv(conv([1, 0.1], [1, 0.1]) + np.array([0, 0, 1.0]), [1, -0.1]),
                               conv(list(np.array(conv([1, 0.1], [1, 0.1])) + np.array([0, 0, 4.0])), [1, 1]))])
case("pc_zmore_example24", [tf([20000 * c for c in EX21_NUM], EX21_DEN)])
case("pc_zmore_example25a", [tf([1, 0], poly_pow([1, 2, 2], 4))])
case("pc_zmore_example25b", [tf([100, 0], poly_pow([1, 2, 2], 4))])
case("pc_zmore_example26a", [tf([1, -0.2, 1.01], conv([1, 0.1], [1, -0.4, 4.04]))])
case("pc_zmore_example26b", [tf([1, -0.2, 1.01], conv([1, -0.3], [1, -0.4, 4.04]))])

# --------------------------------------------------------------------------
# python-control, control/tests/nyquist_test.py (commit e60e5ebc)

# test_nyquist_basic: "previously identified bug" (open-loop pole -0.06, closed-loop +0.06)
NYQ_A = [[-3.56355873, -1.22980795, -1.5626527, -0.4626829, -0.16741484],
         [-8.52361371, -3.60331459, -3.71574266, -0.43839201, 0.41893656],
         [-2.50458726, -0.72361335, -1.77795489, -0.4038419, 0.52451147],
         [-0.281183, 0.23391825, 0.19096003, -0.9771515, 0.66975606],
         [-3.04982852, -1.1091943, -1.40027242, -0.1974623, -0.78930791]]
NYQ_B = [[-0.], [-1.42827213], [0.76806551], [-1.07987454], [0.]]
NYQ_C = [[-0., 0.35557249, 0.35941791, -0., -1.42320969]]
case("pc_nyq_basic_ss5", [ss(NYQ_A, NYQ_B, NYQ_C, [[0]])])
case("pc_nyq_basic_unstable", [tf([10], [1, 2, 2, 1])])
case("pc_nyq_basic_integrator", [tf([1], [1, 3, 2]), tf([1], [1, 0])])
case("pc_nyq_basic_imag_poles", [tf([1], [1, 3, 2]), tf([1], [1, 0, 1])])
case("pc_nyq_basic_origin_and_imag", [tf([1], [1, 3, 2]), tf([1], [1, 0, 1]), tf([1], [1, 0])])
# test_nyquist_fbs_examples (FBS2e Figs. 10.4, 10.6, 10.10), with the exact delay
case("pc_nyq_fbs_10_4_delay", [tf([1.4], [1, 2, 1]), delay(1.0)])
case("pc_nyq_fbs_10_4_cubic", [tf([1], poly_pow([1, 0.6], 3))])
case("pc_nyq_fbs_10_6", [tf([1], conv(S1, [1, 2, 1]))])
case("pc_nyq_fbs_10_10", [tf(conv([3], [1, 12, 36]), conv(S1, [1, 2, 1]))])
# test_nyquist_encirclements
case("pc_nyq_cart_pendulum", [tf([0.02, 0, -0.1, 0], [1, 1, 1, 0.25, 0.04])])
case("pc_nyq_cart_pendulum_x3", [tf([0.06, 0, -0.3, 0], [1, 1, 1, 0.25, 0.04])])
case("pc_nyq_origin_pole", [tf([3], [1, 2, 2, 1, 0])])
case("pc_nyq_second_order", [tf([1], [1, 1, 1])])
# test_nyquist_indent_im / test_nyquist_indent_near_imaginary_axis
case("pc_nyq_indent_im", [tf([1, 1], [1, 0, 1])])
case("pc_nyq_near_imag_axis", [tf([1, 11, 10], [0.01, 1, 0.01, 1])])
# test_no_indent_pole: double lag compensator ((1 + 5/s)/(1 + 0.5/s))^2
case("pc_nyq_double_lag", [tf(conv([1, 5], [1, 5]), conv([1, 0.5], [1, 0.5]))])
# test_nyquist_rescale: 2/(s+1)/s^2
case("pc_nyq_rescale", [tf([2], [1, 1]), tf([1], [1, 0, 0])])
# test_nyquist_indent_near_imaginary_axis's lightly damped variant of FBS 10.10
case("pc_nyq_fbs_10_10_damped", [tf(conv([3], [1, 12, 36]), conv(S1, [1, 1e-4, 1]))])

# --------------------------------------------------------------------------
# ControlSystems.jl, lib/ControlSystemsBase/test/test_analysis.jl (commit b2b7dc43, 2026-05-18)

# issue 1045: a margin found only with negative frequencies in the grid
case("csj_issue1045_ss", [ss([[-1.42119805189796, 1.0, 1.42119805189796, 0.0],
                              [-1.5105265612217906, -1.4146551592967844, 1.009901951359278, 0.0],
                              [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.5, 0.0]],
                             [[0.0], [0.0], [0.0], [0.1]],
                             [[10.006246098625127, 14.146551592967842, 0.0, 0.0]], [[0.0]])])
case("csj_first_order", [tf([1], [1.0, 1])])
case("csj_integrator_lag", [tf([1], [1.0, 1, 0])])
# 100 DemoSystems.double_mass_model() * tf(1, [0.002, 1]): Jm = Jl = 1, k = 100, c0 = c1 = c2 = 1
case("csj_double_mass", [ss([[0.0, 1, 0, 0], [-100, -2, 100, 1], [0, 0, 0, 1], [100, 1, -100, -2]],
                            [[0], [100.0], [0], [0]], [[1, 0, 0, 0]]), tf([1], [0.002, 1])])
case("csj_delaymargin_inf", [tf([0.1], [1, 1])])
# issue 941: C = 0.6 + 30 s, G = (0.04 s^2 + 0.0001 s + 1.1)/(s^2 + 0.03 s + 254.9),
# H = 0.25/(s^2 + s + 0.25), L = C G H e^{-s}
case("csj_issue941", [tf([30, 0.6], [1]), tf([0.04, 0.0001, 1.1], [1, 0.03, 254.9]),
                      tf([0.25], [1, 1, 0.25]), delay(1.0)])
# issue 961: 50/(5 s^3 + 10.25 s^2 + 6.25 s + 1)
case("csj_issue961", [tf([50], [5, 10.25, 6.25, 1])])
# controller-reduction example (JuliaSimControl docs), 18 states
G18_A = [
    [-0.8778418152658126, -0.5578161193611026, 0.6099186362718944, -0.739076573488832, 0.0, -0.7985033210421671, -0.6437387074246465, -1.09990118296936, -0.9415890954623862, -0.6105710677920562, -0.40609522036480955, -0.02167670496721598, -0.0922028349547116, -0.3659595949709856, 0.0, 0.0, 0.0, 0.0],
    [-0.5578161193611026, -0.8220564196754826, -0.4879223680823921, 0.8803386749291978, 0.0, -0.5305709989906725, -0.42546859154084343, -0.7310995753661961, -0.6252826290802145, -0.4179592857573079, -0.274638775913742, -0.00903355930082124, -0.05630074104219519, -0.24851140114082376, 0.0, 0.0, 0.0, 0.0],
    [-12.772894974281625, 7.422755287471556, -8.893245512259899, -0.5983738877209197, 4.4676642940721933e-7, -2.901639071283097, -2.3556062284249624, -3.998192111860942, -3.428202120843976, -2.1327661674537324, -1.4414918123884637, -0.11684112979233667, -0.37069980312317624, -1.2936533657321307, 0.0, 0.0, 0.0, 0.0],
    [9.260923426511168, -10.119661325070803, 1.5927557243537434, -6.10662600432525, 0.0, -2.4254235921784115, -1.9671309526934084, -3.3286180099265987, -2.8499659817055276, -1.7302731969932739, -1.1837682861777055, -0.11782983264763462, -0.3265440770990644, -1.0546003416785925, 0.0, 0.0, 0.0, 0.0],
    [-1.6061109633450728, 0.3963654501432292, -8.331365272058026, -5.264727157230805, -0.001, -7.627995401504769, -6.199926026836587, -10.51167941872737, -9.015447054009817, -5.5777954205960585, -3.778335116508615, -0.3202631508161873, -0.9869003787621273, -3.388660360774488, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 0.0, 0.0, -3.548140511799198, -2.6482424961850004, -7.102082038003319, -6.208194955680467, 0.0, 0.0, 0.0, 0.0, 0.0, -3.548140511799198, -2.6482424961850004, -8.102082038003319, -6.208194955680467],
    [0.0, 0.0, 0.0, 0.0, 0.0, -2.648242496185001, -2.0513640329992824, -5.597632716308486, -3.3299392371108265, 0.0, 0.0, 0.0, 0.0, 0.0, -2.648242496185001, -2.0513640329992824, -5.597632716308486, -4.3299392371108265],
    [0.0, 0.0, 0.0, 0.0, 0.0, -18.102082038003317, 4.4023672836915155, -24.873852981120933, -13.163260306077984, 2.3828136105535203, 2.0893223444460514, 2.283219179019077, 2.191129612074663, 0.9999995532335706, -8.102082038003319, -5.5976327163084845, -21.873852981120933, -16.163260306077984],
    [0.0, 0.0, 0.0, 0.0, 0.0, 3.7918050443195312, -14.329939237110827, -13.16326030607799, -15.408656206873678, 0.0, 0.0, 0.0, 0.0, 0.0, -6.208194955680469, -4.3299392371108265, -16.16326030607799, -12.408656206873678],
    [0.0, 0.0, 0.0, 0.0, 0.0, -2.350321265186566, -1.6840654718182213, -5.594310418261385, -4.101569094377303, -1.488412883057869, -0.9639113397259123, 0.5882419313046784, -0.8312794084435436, -0.3659595949709856, -1.5518179441443989, -1.040326764393575, -4.494409235292025, -3.159979998914917],
    [0.0, 0.0, 0.0, 0.0, 0.0, -2.2279953968524775, -1.5507658631630432, -5.630031465101207, -4.120845772910192, -0.9757754051184105, -1.0966951955892246, -0.4969559273832133, 0.8240379338870026, -0.24851140114082376, -1.6974243978618049, -1.1252972716221998, -4.898931889735011, -3.4955631438299775],
    [0.0, 0.0, 0.0, 0.0, 0.0, -3.8534645754285197, -3.020606376036092, -6.73680504859119, -5.278229500140075, -14.905661141735358, 5.981263475083093, -9.010086642052235, -0.969073690844096, -1.2936529189657013, -0.9518255041454229, -0.6650001476111296, -2.7386129367302487, -1.850027379296099],
    [0.0, 0.0, 0.0, 0.0, 0.0, -4.441954983917959, -3.3488668822504266, -9.320785111635601, -6.79570619414841, 7.530650229517894, -11.303429611248509, 1.4749258917061088, -6.433170081424314, -1.0546003416785925, -2.016531391739547, -1.381735929557018, -5.9921671017090015, -3.945740212442883],
    [0.0, 0.0, 0.0, 0.0, 0.0, -24.18765275168101, -17.451102917064617, -57.03910030189987, -42.6620899621136, -7.183906383941132, -3.3819696663653858, -8.651628422874213, -6.251627535992933, -3.3896603607744877, -16.55965735017624, -11.251176890228031, -46.5274208831725, -33.64664290810378],
    [0.0] * 16 + [1.0, 0.0],
    [0.0] * 17 + [1.0],
    [0.0] * 14 + [-10.0, 10.0, -3.0, 3.0],
    [0.0] * 14 + [10.0, -10.0, 3.0, -3.0]]
G18_B = [[0.0]] * 16 + [[1.0], [0.0]]
G18_C = [[2.3828136105535203, 2.0893223444460514, 2.283219179019077, 2.191129612074663, 0.9999995532335706] + [0.0] * 13]
case("csj_controller_reduction_ss18", [ss(G18_A, G18_B, G18_C, [[0.0]])])
# "System with RHP poles and zeros but stable in closed loop"
case("csj_rhp_poles_zeros_ss6", [ss(
    [[-83.25487376152321, 26.76511464761918, -43.73380610734441, -27.90719213203418, -9.51838201282524, 21.932907840445864],
     [-15.234225958115879, -7.005196625072119, -18.09631269583633, -1.5182977493068577, -18.323658349439512, 32.32164964342026],
     [0.0, 23.7278286542071, -2.198121109985474, -17.293997884135962, 19.215332126022005, -31.45685591523796],
     [0.0, 0.0, -20.278223915399145, -9.092020460145815, -11.728147286799778, 21.40857710364235],
     [0.0, 0.0, 0.0, -0.4760794287541981, -3.7362512320067136, 5.668501934932698],
     [0.0, 0.0, 0.0, 0.0, -2.469694372034253, 3.7916178279085737]],
    [[9.65940730736899], [0.0], [0.0], [0.0], [0.0], [0.0]],
    [[0.0, 4.9399258118993306, -5.6197700696954245, -4.845153904367337, 0.28951168477387096, 0.28822873250094244]],
    [[0.0]])])
# "Tricky case" (reddit r/ControlTheory): OL = Cb C1 C2 C3 e^{-3 tau s} / ((C1 - a s)(C2 - a s)(C3 - a s))
# with Ci = (kp_i + ki_i/s)/(t s + 1); since Ci/(Ci - a s) = n_i/(n_i - a s^2 (t s + 1)) with
# n_i = kp_i s + ki_i, OL = n_b/(s (t s + 1)) * prod_i n_i/(n_i - a t s^3 - a s^2) * e^{-540 s}.
_kpu, _kiu, _t, _tau, _a = -10.593216768722073, -0.00063, 1000.0, 180.0, 1 / 8.3738067325406132e-5
_kpd, _kid = 15.92190277847431, 0.000790960718241793
_kpo, _kio = -10.39321676872207317, -0.00063
_blocks = [tf([_kpd, _kid], [_t, 1, 0])]
for kp, ki in ((_kpu, _kiu), (_kpu, _kiu), (_kpo, _kio)):
    _blocks.append(tf([kp, ki], [-_a * _t, -_a, kp, ki]))
_blocks.append(delay(3 * _tau))
case("csj_reddit_tricky", _blocks)
# isunstable tests: the double integrator and the repeated imaginary poles, as loops
case("csj_double_integrator", [tf([1], [1, 0, 0])])
case("csj_repeated_imag_poles", [zpk([1], [1j, 1j, -1j, -1j], 1)])
case("csj_almost_repeated_imag_poles", [zpk([1], [1j + 1e-8j, 1j, -1j - 1e-8j, -1j], 1)])

# --------------------------------------------------------------------------
# Octave control package (gnu-octave/pkg-control, commit f39e2625, 2026-07-27)

# inst/margin.m, %!test block: sysc = tf ([24], [1, 6, 11, 6])
case("oct_margin_sysc", [tf([24], [1, 6, 11, 6])])
# inst/VLFamp.m demo: L = TFopen * b, TFopen = a0 (1 + s/z1)/(1 + s/p1)/(1 + s/p2), b = 1/10
_a0, _p1, _p2, _z1 = 1e7, 55.0, 1e6, 4.3e6
case("oct_vlfamp", [tf([0.1 * _a0 / _z1, 0.1 * _a0], conv([1 / _p1, 1], [1 / _p2, 1]))])
# inst/optiPID.m: P = tf (1, conv ([1, 1, 1], [1, 4, 6, 4, 1])), margin (P)
case("oct_optipid_plant", [tf([1], conv([1, 1, 1], [1, 4, 6, 4, 1]))])


# ============================================================== the maths

def mpf(x):
    return mp.mpf(float(x))


def p_mul(a, b):
    out = [mp.mpc(0)] * (len(a) + len(b) - 1)
    for i, x in enumerate(a):
        for j, y in enumerate(b):
            out[i + j] += x * y
    return out


def p_add(a, b):
    n = max(len(a), len(b))
    a = [mp.mpc(0)] * (n - len(a)) + list(a)
    b = [mp.mpc(0)] * (n - len(b)) + list(b)
    return [x + y for x, y in zip(a, b)]


def p_trim(a):
    i = 0
    while i < len(a) - 1 and a[i] == 0:
        i += 1
    return a[i:]


def ss_to_tf(blk):
    a = mp.matrix([[mpf(x) for x in r] for r in blk["a"]])
    n = a.rows
    b = mp.matrix([[mpf(r[0])] for r in blk["b"]])
    c = mp.matrix([[mpf(x) for x in blk["c"][0]]])
    d = mpf(blk["d"][0][0]) if blk.get("d") else mp.mpf(0)
    eye = mp.eye(n)
    m = eye
    coeffs = [mp.mpf(1)]
    num = []
    for k in range(1, n + 1):
        if k > 1:
            m = a * m + coeffs[-1] * eye
        num.append((c * m * b)[0, 0])
        am = a * m
        coeffs.append(-sum(am[i, i] for i in range(n)) / k)
    # Coefficients that vanish exactly (e.g. integrators) come out of the
    # recursion as rounding residue of ~1e-75 relative: make them zero.
    big = max(abs(x) for x in coeffs)
    den = [x if abs(x) > mp.mpf(10) ** -50 * big else mp.mpf(0) for x in coeffs]
    big = max([abs(x) for x in num] + [mp.mpf(0)])
    num = [x if abs(x) > mp.mpf(10) ** -50 * big else mp.mpf(0) for x in num]
    num = p_add([mp.mpf(0)] + num, [d * x for x in den])
    return [mp.mpc(x) for x in num], [mp.mpc(x) for x in den]


def block_tf(blk):
    if "tf" in blk:
        return [mp.mpc(mpf(x)) for x in blk["tf"]["num"]], [mp.mpc(mpf(x)) for x in blk["tf"]["den"]]
    if "zpk" in blk:
        z = blk["zpk"]
        num = [mp.mpc(mpf(z["gain"]))]
        for re, im in z["zeros"]:
            num = p_mul(num, [mp.mpc(1), -mp.mpc(mpf(re), mpf(im))])
        den = [mp.mpc(1)]
        for re, im in z["poles"]:
            den = p_mul(den, [mp.mpc(1), -mp.mpc(mpf(re), mpf(im))])
        return num, den
    if "ss" in blk:
        return ss_to_tf(blk["ss"])
    raise ValueError(blk)


class Loop:
    def __init__(self, spec):
        self.num, self.den, self.tau = [mp.mpc(1)], [mp.mpc(1)], mp.mpf(0)
        self.open_poles = []
        for blk in spec["blocks"]:
            if "delay" in blk:
                self.tau += mpf(blk["delay"])
                continue
            n, d = block_tf(blk)
            self.num, self.den = p_mul(self.num, p_trim(n)), p_mul(self.den, p_trim(d))
            self.open_poles += roots(d)
        self.num = [mp.re(x) for x in p_trim(self.num)]
        self.den = [mp.re(x) for x in p_trim(self.den)]

    def rat(self, s):
        return mp.polyval(self.num, s) / mp.polyval(self.den, s)

    def L(self, w):
        s = mp.mpc(0, w)
        return self.rat(s) * mp.exp(-s * self.tau)


def roots(p):
    p = p_trim([mp.mpc(x) for x in p])
    zeros_at_origin = 0
    while len(p) > 1 and p[-1] == 0:
        p = p[:-1]
        zeros_at_origin += 1
    out = [mp.mpc(0)] * zeros_at_origin
    if len(p) > 1:
        try:
            out += list(mp.polyroots(p, maxsteps=2000, extraprec=600))
        except mp.libmp.NoConvergence:
            # clusters (repeated roots) converge linearly: accept the result
            # once its error bound is far below anything the tests resolve
            rs, err = mp.polyroots(p, maxsteps=40000, extraprec=1200, error=True)
            assert err < mp.mpf(10) ** -15, ("roots of a cluster", err)
            out += list(rs)
    return out


def jw_poly(p):
    """Ascending complex coefficients of p(jw) in w."""
    asc = list(reversed(p))
    return [c * (mp.mpc(0, 1) ** k) for k, c in enumerate(asc)]


def asc_mul(a, b):
    out = [mp.mpc(0)] * (len(a) + len(b) - 1)
    for i, x in enumerate(a):
        for j, y in enumerate(b):
            out[i + j] += x * y
    return out


def real_positive_roots_in_x(asc_even):
    """Positive real w with P(w) = 0 for an even real polynomial P given in
    ascending powers of w: roots of Q(x) = P(sqrt x), x > 0."""
    q = [asc_even[k] for k in range(0, len(asc_even), 2)]
    while len(q) > 1 and q[-1] == 0:
        q.pop()
    if len(q) <= 1:
        return []
    desc = list(reversed(q))
    out = []
    rs = roots(desc)
    scale = max(abs(r) for r in rs) if rs else 1
    for r in rs:
        if abs(mp.im(r)) <= mp.mpf(10) ** -30 * max(1, abs(r)) and mp.re(r) > 0:
            x = mp.re(r)
            try:
                x = mp.findroot(lambda t: mp.polyval(desc, t), x, tol=mp.mpf(10) ** -70)
            except (ValueError, ZeroDivisionError):
                pass
            out.append(mp.sqrt(x))
    del scale
    return sorted(out)


def wrap_deg(d):
    x = d % 360
    if x > 180:
        x -= 360
    return x


def phase_crossovers_rational(lp):
    n, d = jw_poly(lp.num), jw_poly(lp.den)
    dc = [mp.conj(x) for x in d]
    im = [mp.im(x) for x in asc_mul(n, dc)]
    # odd polynomial: w * Q(w^2)
    odd = [mp.mpf(0)] + [im[k] for k in range(1, len(im))][:]
    shifted = [im[k + 1] if k + 1 < len(im) else mp.mpf(0) for k in range(len(im))]
    del odd
    ws = real_positive_roots_in_x(shifted)
    out = []
    for w in ws:
        if abs(mp.polyval(lp.den, mp.mpc(0, w))) == 0:
            continue
        v = lp.L(w)
        if mp.re(v) < 0:
            out.append({"freq": w, "factor": 1 / abs(v)})
    if lp.den[-1] != 0:
        l0 = lp.num[-1] / lp.den[-1]
        if l0 < 0:
            out.insert(0, {"freq": mp.mpf(0), "factor": 1 / abs(l0)})
    return out


def gain_crossovers(lp):
    n, d = jw_poly(lp.num), jw_poly(lp.den)
    nn = asc_mul(n, [mp.conj(x) for x in n])
    dd = asc_mul(d, [mp.conj(x) for x in d])
    m = max(len(nn), len(dd))
    nn += [mp.mpc(0)] * (m - len(nn))
    dd += [mp.mpc(0)] * (m - len(dd))
    diff = [mp.re(x - y) for x, y in zip(nn, dd)]
    out = []
    for w in real_positive_roots_in_x(diff):
        v = lp.L(w)
        out.append({"freq": w, "deg": wrap_deg(180 + mp.degrees(mp.arg(v)))})
    return out


def np_rat(lp, ws):
    """The rational part at jw in binary64 (scans only; results are polished in mp)."""
    s = 1j * np.asarray(ws)
    return np.polyval([float(x) for x in lp.num], s) / np.polyval([float(x) for x in lp.den], s)


def phase_crossovers_delay(lp, w_lo, w_hi, points):
    ws = np.logspace(math.log10(w_lo), math.log10(w_hi), points)
    ph_rat = np.unwrap(np.angle(np_rat(lp, ws)))
    ph = ph_rat - ws * float(lp.tau)
    out = []
    # arg L = (2k - 1) pi  <=>  (ph + pi) / (2 pi) crosses the integer k
    u = (ph + math.pi) / (2 * math.pi)
    fl = np.floor(u)
    for i in np.nonzero(fl[:-1] != fl[1:])[0]:
        a, b = int(fl[i]), int(fl[i + 1])
        r_i = lp.rat(mp.mpc(0, mpf(ws[i])))
        for k in range(min(a, b) + 1, max(a, b) + 1):
            target = mp.mpf(2 * k - 1) * mp.pi

            # the unwrapped phase at ws[i], exact: arg R plus a whole number of turns
            turns = round((ph_rat[i] - float(mp.arg(r_i))) / (2 * math.pi))
            base = mp.arg(r_i) + 2 * mp.pi * turns

            def f(w, r_i=r_i, base=base, target=target):
                return base + mp.arg(lp.rat(mp.mpc(0, w)) / r_i) - w * lp.tau - target

            w = mp.findroot(f, (mpf(ws[i]), mpf(ws[i + 1])), solver="illinois", tol=mp.mpf(10) ** -50,
                            maxsteps=400, verify=False)
            w = mp.findroot(f, w, solver="secant", tol=mp.mpf(10) ** -60, maxsteps=100, verify=False)
            v = lp.L(w)
            assert mp.re(v) < 0 and abs(mp.im(v)) < mp.mpf(10) ** -30 * abs(v), (w, v)
            out.append({"freq": w, "factor": 1 / abs(v)})
    return sorted(out, key=lambda m: m["freq"])


def winding_unstable_count(lp):
    """Z = P - (winding of 1 + L along the upward imaginary axis, indented
    to the right around poles on the axis) / 2 pi. Only poles at s = 0 on the
    axis are supported (the cases here)."""
    p = sum(1 for q in lp.open_poles if mp.re(q) > mp.mpf(10) ** -40)
    axis_poles = [q for q in lp.open_poles if abs(mp.re(q)) <= mp.mpf(10) ** -40]
    assert all(abs(q) <= mp.mpf(10) ** -40 for q in axis_poles), ("winding: axis poles off the origin", axis_poles)
    r = mp.mpf(10) ** -8

    def f_axis(w):
        return 1 + lp.L(w)

    total = mp.mpf(0)
    if axis_poles:
        # quarter circle s = r e^{j theta}, theta 0 -> pi/2
        def f_arc(th):
            s = r * mp.exp(mp.mpc(0, th))
            return 1 + lp.rat(s) * mp.exp(-s * lp.tau)

        total += track(f_arc, mp.mpf(0), mp.pi / 2)
        start = r
    else:
        start = mp.mpf(0)
    # upper end: |L| < 1e-6 from there on (strictly proper loops)
    # (biproper loops: until L is within 1e-9 of L(inf); the arc at infinity adds nothing)
    linf = lp.num[0] / lp.den[0] if len(lp.num) == len(lp.den) else mp.mpf(0)
    w_hi = mp.mpf(1)
    while abs(lp.rat(mp.mpc(0, w_hi)) - linf) > mp.mpf(10) ** -9:
        w_hi *= 2
    total += track_log(f_axis, start, w_hi)
    z = p - 2 * total / (2 * mp.pi)
    zi = int(mp.nint(z))
    assert abs(z - zi) < 1e-6, ("winding not an integer", z)
    return zi


def track(f, a, b, depth=0):
    """Continuous change of arg f on [a, b], by adaptive bisection."""
    fa, fb = f(a), f(b)
    d = mp.arg(fb / fa)
    if abs(d) < 0.1 or depth > 60:
        m = (a + b) / 2
        fm = f(m)
        d1, d2 = mp.arg(fm / fa), mp.arg(fb / fm)
        if abs(d1 + d2 - d) < mp.mpf(10) ** -20 and abs(d) < 0.1:
            return d
        if depth > 60:
            return d1 + d2
    m = (a + b) / 2
    return track(f, a, m, depth + 1) + track(f, m, b, depth + 1)


def track_log(f, a, b):
    """track() on [a, b] split into pieces of a tenth of a decade (a = 0 allowed)."""
    total = mp.mpf(0)
    lo = a if a > 0 else mp.mpf(10) ** -8
    if a == 0:
        total += track(f, mp.mpf(0), lo)
    x = lo
    while x < b:
        y = min(b, x * mp.mpf(10) ** 0.1)
        total += track(f, x, y)
        x = y
    return total


def peak_s(lp, marginal):
    if marginal:
        return None, None
    corners = [abs(r) for r in roots(lp.num) + roots(lp.den) if abs(r) > 0]
    lo = float(min(corners)) / 1e4 if corners else 1e-4
    hi = float(max(corners)) * 1e4 if corners else 1e4
    if lp.tau > 0:
        hi = max(hi, 1e3 / float(lp.tau))
        w = 1.0
        while abs(complex(lp.rat(mp.mpc(0, w)))) > 1e-8:
            w *= 2
        hi = min(hi, w * 10)
    ws = np.logspace(math.log10(lo), math.log10(hi), 20000 if lp.tau == 0 else 200000)

    def s_mag(w):
        return 1 / abs(1 + lp.L(w))

    sv = 1 / np.abs(1 + np_rat(lp, ws) * np.exp(-1j * ws * float(lp.tau)))
    best, best_w = None, None
    # limits
    l0 = lp.num[-1] / lp.den[-1] if lp.den[-1] != 0 else None
    cands = []
    if l0 is None:
        cands.append((mp.mpf(0), mp.mpf(0)))
    else:
        cands.append((1 / abs(1 + l0), mp.mpf(0)))
    deg = len(lp.num) - len(lp.den)
    linf = lp.num[0] / lp.den[0] if deg == 0 else mp.mpf(0)
    cands.append((1 / abs(1 + linf), None))
    order = np.argsort(-sv)
    idx = [i for i in range(1, len(ws) - 1) if sv[i] >= sv[i - 1] and sv[i] >= sv[i + 1]]
    idx = sorted(idx, key=lambda i: -sv[i])[:8]
    del order
    gr = (mp.sqrt(5) - 1) / 2
    for i in idx:
        a, b = mp.log(mpf(ws[i - 1])), mp.log(mpf(ws[i + 1]))
        fn = lambda u: s_mag(mp.exp(u))  # noqa: E731
        c, d = b - gr * (b - a), a + gr * (b - a)
        fc, fd = fn(c), fn(d)
        for _ in range(400):
            if b - a < mp.mpf(10) ** -30:
                break
            if fc > fd:
                b, d, fd = d, c, fc
                c = b - gr * (b - a)
                fc = fn(c)
            else:
                a, c, fc = c, d, fd
                d = a + gr * (b - a)
                fd = fn(d)
        u = (a + b) / 2
        cands.append((fn(u), mp.exp(u)))
    for v, w in cands:
        if best is None or v > best:
            best, best_w = v, w
    return best, best_w


def analyse(c):
    lp = Loop(c["loop"])
    out = {}
    out["open_loop_rhp"] = sum(1 for q in lp.open_poles if mp.re(q) > 0)
    tiny = mp.mpf(10) ** -30
    if lp.tau == 0:
        gms = phase_crossovers_rational(lp)
        cl = roots(p_add([mp.mpc(x) for x in lp.den], [mp.mpc(x) for x in lp.num]))
        rhp = sum(1 for r in cl if mp.re(r) >= -tiny)
        marginal = any(abs(mp.re(r)) <= tiny for r in cl)
        if not marginal and all(abs(q) <= tiny or abs(mp.re(q)) > tiny for q in lp.open_poles):
            z = winding_unstable_count(lp)
            assert z == rhp, (c["name"], "winding", z, "roots", rhp)
        out["closed_loop_poles_max_re"] = max(mp.re(r) for r in cl)
    else:
        corners = [abs(r) for r in roots(lp.num) + roots(lp.den) if abs(r) > 0]
        w_lo = float(min(corners)) / 1e3 if corners else 1e-3
        # up to |L| < 5e-6 (GM factor 2e5; the test compares factors up to 1e5,
        # where waterbed's automatic grid stops)
        w = 1.0
        while abs(complex(lp.rat(mp.mpc(0, w)))) > 5e-6:
            w *= 1.25
        # steps of at most 0.25 rad in w tau
        pts = int(max(200000, 4 * w * float(lp.tau) * math.log(w / w_lo)))
        gms = phase_crossovers_delay(lp, w_lo, w, pts)
        rhp = winding_unstable_count(lp)
        marginal = False
    out["gain_margins"] = gms
    out["phase_margins"] = gain_crossovers(lp)
    out["closed_loop_rhp"] = rhp
    out["marginal"] = marginal
    out["closed_loop_stable"] = rhp == 0 and not marginal
    ms, msw = peak_s(lp, marginal)
    out["ms"], out["ms_freq"] = ms, msw
    return out


def clean(o):
    if isinstance(o, dict):
        return {k: clean(v) for k, v in o.items()}
    if isinstance(o, list):
        return [clean(v) for v in o]
    if isinstance(o, (mp.mpf,)):
        return float(o)
    return o


def main():
    out = {"generator": "tests/golden/gen_peers.py", "mpmath_version": mp.__version__,
           "digits": mp.mp.dps, "cases": []}
    import multiprocessing
    with multiprocessing.Pool(3) as pool:
        results = pool.map(analyse, CASES)
    for c, r in zip(CASES, results):
        rec = {"name": c["name"], "loop": c["loop"]}
        rec.update(clean(r))
        out["cases"].append(rec)
        print(c["name"], "stable" if r["closed_loop_stable"] else "UNSTABLE",
              "gm", [(float(m["freq"]), float(m["factor"])) for m in r["gain_margins"]][:6],
              "pm", [(float(m["freq"]), float(m["deg"])) for m in r["phase_margins"]][:6],
              "ms", None if r["ms"] is None else float(r["ms"]))
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "peers.json")
    with open(path, "w") as f:
        json.dump(out, f, indent=1)
        f.write("\n")
    print(len(CASES), "cases written to", path)


if __name__ == "__main__":
    main()
