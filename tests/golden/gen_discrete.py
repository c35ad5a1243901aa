#!/usr/bin/env python3
"""Golden references from python-control for tests/discrete.rs.

Regenerate with (from the crate root):

    python3 tests/golden/gen_discrete.py

which writes tests/golden/discrete.json. Deterministic (no randomness, no
clock); needs python-control >= 0.10.2, numpy and scipy. The Rust test
embeds the JSON, so `cargo test` needs no Python.

Two parts:

* "sampled": continuous blocks (tf or ss, in the CLI's JSON format) sampled
  by control.sample_system(sys, dt, method, prewarp_frequency=...), method
  "zoh" or "tustin" (python-control's "bilinear"), and the sampled
  system's response H(e^{j theta}) at fixed theta (control's own
  frequency evaluation, sys(z)). The Rust test evaluates waterbed's c2d of
  the same blocks there.

* "loops": discrete loops L(z) (dtf blocks, or c2d blocks that python-control
  samples the same way), with control.stability_margins(L, returnall=True)
  (gm, pm, wpc, wgc; python-control solves the crossover conditions as
  polynomials on the unit circle), closed-loop stability from the poles of
  control.feedback(L, 1), and M_s = max |1/(1 + L(e^{jwT}))| over
  200000 points uniform in theta on (0, pi], the 5 largest local maxima
  polished by scipy.optimize.minimize_scalar (bounded, xatol 1e-13), with
  theta = 0 and pi as candidates. Beside python-control's margins, a
  dense reference from the same grid: every sign change of Im L with
  Re L < 0 (phase crossover) and of |L| - 1 (gain crossover), refined by
  scipy.optimize.brentq (xtol 1e-14), plus z = -1 when L(-1) < 0. For each
  python-control phase crossover the record keeps the residual
  |Im L(wpc)|/|L(wpc)|: python-control's polynomial method (and its 'frd'
  fallback) can report a crossover where Im L is far from zero (the
  "resonant" loop: 0.28 at its wpc), and the Rust test only holds waterbed
  to python-control's gm where that residual is below 1e-6.

* "responses": step responses of stable loops split into controller C (the
  first `controller_blocks` blocks) and plant P, by control.step_response
  at the sample instants k*dt, k = 0..steps: reference y of
  feedback(C*P, 1), output disturbance of feedback(1, C*P), input
  disturbance of feedback(P, C), and the actuator demand feedback(C, P)
  delayed by the plant's delay samples (what the actuator receives; a
  delay block, here a continuous delay of one sample inside a c2d, not a
  1/z factor, which is part of the plant's dynamics).
"""

import json
import math
import os

import control
import numpy as np
import scipy.optimize

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "discrete.json")
THETAS = [1e-3, 0.01, 0.1, 0.5, 1.0, 2.0, 3.0, math.pi - 1e-3]
GRID_POINTS = 200_000

# The demo's airframe (Eq. 9 derivatives of src/job/examples.rs) as a state
# space with output q: x = [alpha, q].
AIRFRAME = {"ss": {"a": [[-1.2, 1.0], [18.0, -1.0]], "b": [[-0.15], [25.0]],
                   "c": [[0.0, 1.0]], "d": [[0.0]]}}
ACTUATOR = {"tf": {"num": [20.2], "den": [1.0, 20.2]}}
GYRO = {"tf": {"num": [1.0], "den": [0.02, 1.0]}}
PI = {"tf": {"num": [0.18, 1.9], "den": [1.0, 0.0]}}
LEAD2 = {"tf": {"num": [25.0, 600.0, 3600.0], "den": [1.0, 120.0, 3600.0]}}
DT = 0.025


def system(block):
    if "tf" in block:
        return control.tf(block["tf"]["num"], block["tf"]["den"])
    s = block["ss"]
    return control.tf(control.ss(s["a"], s["b"], s["c"], s["d"]))


def series(blocks):
    out = control.tf([1.0], [1.0])
    for b in blocks:
        out = out * system(b)
    return out


def sampled(blocks, dt, method, prewarp=None):
    sys = series(blocks)
    pc_method = "bilinear" if method == "tustin" else method
    if prewarp is None:
        return control.sample_system(sys, dt, pc_method)
    return control.sample_system(sys, dt, pc_method, prewarp_frequency=prewarp)


def c2d_block(blocks, dt, method, prewarp=None):
    spec = {"dt": dt, "method": method, "blocks": blocks}
    if prewarp is not None:
        spec["prewarp"] = prewarp
    return {"c2d": spec}


def response(sysd, theta):
    v = complex(sysd(np.exp(1j * theta)))
    return [v.real, v.imag]


SAMPLED = [
    ("lag_zoh", [{"tf": {"num": [3.0], "den": [1.0, 3.0]}}], 0.1, "zoh", None),
    ("second_order_zoh", [{"tf": {"num": [1.0, 2.0], "den": [1.0, 0.7, 25.0]}}], DT, "zoh", None),
    ("second_order_tustin", [{"tf": {"num": [1.0, 2.0], "den": [1.0, 0.7, 25.0]}}], DT,
     "tustin", None),
    ("second_order_tustin_prewarp", [{"tf": {"num": [1.0, 2.0], "den": [1.0, 0.7, 25.0]}}],
     DT, "tustin", 30.0),
    ("demo_plant_zoh", [ACTUATOR, AIRFRAME, GYRO], DT, "zoh", None),
    ("demo_controller_tustin", [PI, LEAD2], DT, "tustin", None),
    ("unstable_zoh", [{"tf": {"num": [4.0], "den": [1.0, 3.0, -10.0]}}], 0.05, "zoh", None),
    ("resonance_zoh", [{"tf": {"num": [3600.0], "den": [1.0, 0.6, 3600.0]}}], 0.01, "zoh",
     None),
]


def one_sample_delay(dt):
    return {"dtf": {"num": [1.0], "den": [1.0, 0.0], "dt": dt}}


LOOPS = [
    # The demo loop at 40 Hz: Tustin controller, ZOH plant, one sample of
    # computation delay.
    ("demo_40hz", [c2d_block([PI, LEAD2], DT, "tustin"),
                   c2d_block([ACTUATOR, AIRFRAME, GYRO], DT, "zoh"), one_sample_delay(DT)]),
    ("demo_40hz_no_delay", [c2d_block([PI, LEAD2], DT, "tustin"),
                            c2d_block([ACTUATOR, AIRFRAME, GYRO], DT, "zoh")]),
    ("unstable_first_order", [{"dtf": {"num": [1.0], "den": [1.0, -1.5], "dt": 0.1}}]),
    ("pi_on_lag", [c2d_block([{"tf": {"num": [2.0, 3.0], "den": [1.0, 0.0]}}], 0.05, "tustin"),
                   c2d_block([{"tf": {"num": [5.0], "den": [1.0, 6.0, 5.0]}}], 0.05, "zoh")]),
    ("resonant", [{"dtf": {"num": [0.005], "den": [1.0], "dt": 0.01}},
                  c2d_block([{"tf": {"num": [3600.0], "den": [1.0, 0.6, 3600.0]}},
                             {"tf": {"num": [10.0], "den": [1.0, 10.0]}}], 0.01, "zoh"),
                  one_sample_delay(0.01)]),
    ("third_order", [{"dtf": {"num": [0.05, 0.04], "den": [1.0, -2.2, 1.61, -0.39], "dt": 0.2}}]),
]


RESPONSES = [
    # (loop name in LOOPS, controller blocks, plant delay samples, steps)
    ("demo_40hz", 1, 0, 120),
    ("demo_40hz_no_delay", 1, 0, 120),
    ("pi_on_lag", 1, 0, 100),
    ("demo_40hz_delay_block", 1, 1, 120),
]

# The demo loop with its computation delay as a delay block: waterbed
# samples {"delay": DT} inside the c2d exactly (one sample); python-control
# gets the same z^-1 appended to the sampled plant.
DELAY_BLOCK_LOOP = [c2d_block([PI, LEAD2], DT, "tustin"),
                    c2d_block([ACTUATOR, AIRFRAME, GYRO, {"delay": DT}], DT, "zoh")]


def step_samples(sys, steps):
    t = np.arange(steps + 1) * sys.dt
    r = control.step_response(sys, T=t)
    return [float(x) for x in np.asarray(r.outputs).ravel()]


def responses():
    loops = dict(LOOPS)
    out = []
    for name, k, delay, steps in RESPONSES:
        if name == "demo_40hz_delay_block":
            blocks = DELAY_BLOCK_LOOP
            parts = [sampled([PI, LEAD2], DT, "tustin"),
                     sampled([ACTUATOR, AIRFRAME, GYRO], DT, "zoh"),
                     control.tf([1.0], [1.0, 0.0], DT)]
        else:
            blocks = loops[name]
            parts = [discrete_system(b) for b in blocks]
        c, p = parts[0], parts[1]
        for extra in parts[2:]:
            p = p * extra
        for extra in parts[1:k]:
            c = c * extra
        z_delay = control.tf([1.0], [1.0] + [0.0] * delay, c.dt)
        out.append({
            "name": name,
            "loop": {"blocks": blocks},
            "controller_blocks": k,
            "dt": c.dt,
            "steps": steps,
            "reference": step_samples(control.feedback(c * p, 1), steps),
            "output_disturbance": step_samples(control.feedback(control.tf([1.0], [1.0], c.dt), c * p), steps),
            "input_disturbance": step_samples(control.feedback(p, c), steps),
            "actuator": step_samples(control.feedback(c, p) * z_delay, steps),
        })
    return out


def discrete_system(block):
    if "dtf" in block:
        d = block["dtf"]
        return control.tf(d["num"], d["den"], d["dt"])
    c = block["c2d"]
    return sampled(c["blocks"], c["dt"], c["method"], c.get("prewarp"))


def clean(x):
    x = float(x)
    return x if math.isfinite(x) else None


def peak_ms(L, dt):
    def ms(theta):
        return abs(1.0 / (1.0 + complex(L(np.exp(1j * theta)))))

    th = np.linspace(0.0, math.pi, GRID_POINTS + 1)[1:]
    z = np.exp(1j * th)
    v = np.array([complex(x) for x in L(z)]) if np.ndim(L(z)) else L(z)
    m = 1.0 / np.abs(1.0 + v)
    interior = np.where((m[1:-1] >= m[:-2]) & (m[1:-1] >= m[2:]))[0] + 1
    cands = list(interior[np.argsort(-m[interior])][:5]) + [int(np.argmax(m))]
    best, where = ms(0.0), 0.0
    if not math.isfinite(best):
        best = 0.0
    for k in set(cands):
        a, b = th[max(k - 1, 0)], th[min(k + 1, len(th) - 1)]
        r = scipy.optimize.minimize_scalar(lambda t: -ms(t), bounds=(a, b), method="bounded",
                                           options={"xatol": 1e-13})
        for val, t in ((-float(r.fun), float(r.x)), (float(m[k]), float(th[k]))):
            if val > best:
                best, where = val, t
    if ms(math.pi) > best:
        best, where = ms(math.pi), math.pi
    return best, where / dt


def dense_crossovers(L, dt):
    def at(theta):
        return complex(L(np.exp(1j * theta)))

    th = np.linspace(0.0, math.pi, GRID_POINTS + 1)[1:]
    v = np.asarray(L(np.exp(1j * th)), dtype=complex)
    phase, gain = [], []
    for i in range(len(th) - 1):
        a, b = v[i], v[i + 1]
        if (a.imag < 0) != (b.imag < 0) and (a.real < 0 or b.real < 0) and np.isfinite(a) \
                and np.isfinite(b):
            t = scipy.optimize.brentq(lambda x: at(x).imag, th[i], th[i + 1], xtol=1e-14)
            if at(t).real < 0:
                phase.append([t / dt, 1.0 / abs(at(t))])
        ga, gb = abs(a) - 1.0, abs(b) - 1.0
        if (ga < 0) != (gb < 0) and np.isfinite(ga) and np.isfinite(gb):
            t = scipy.optimize.brentq(lambda x: abs(at(x)) - 1.0, th[i], th[i + 1], xtol=1e-14)
            deg = 180.0 + math.degrees(np.angle(at(t)))
            gain.append([t / dt, deg - 360.0 if deg > 180.0 else deg])
    end = at(math.pi)
    if end.real < 0 and abs(end.imag) <= 1e-12 * abs(end):
        phase.append([math.pi / dt, 1.0 / abs(end)])
    return phase, gain


def residual(L, w, dt):
    v = complex(L(np.exp(1j * w * dt)))
    return abs(v.imag) / abs(v) if v != 0 else None


def main():
    sampled_out = []
    for name, blocks, dt, method, prewarp in SAMPLED:
        sysd = sampled(blocks, dt, method, prewarp)
        num, den = control.tfdata(sysd)
        sampled_out.append({
            "name": name,
            "block": c2d_block(blocks, dt, method, prewarp),
            "num": [float(x) for x in np.atleast_1d(num[0][0])],
            "den": [float(x) for x in np.atleast_1d(den[0][0])],
            "thetas": THETAS,
            "response": [response(sysd, t) for t in THETAS],
        })
    loops_out = []
    for name, blocks in LOOPS:
        L = control.tf([1.0], [1.0], True)
        dt = None
        for b in blocks:
            sysb = discrete_system(b)
            dt = sysb.dt
            L = sysb if L.dt is True else L * sysb
        gm, pm, sm, wpc, wgc, wms = control.stability_margins(L, returnall=True)
        cl = control.feedback(L, 1)
        stable = bool(np.all(np.abs(cl.poles()) < 1.0))
        ms, ms_freq = peak_ms(L, dt)
        phase, gain = dense_crossovers(L, dt)
        loops_out.append({
            "name": name,
            "loop": {"blocks": blocks},
            "dt": dt,
            "gm": [clean(x) for x in np.atleast_1d(gm)],
            "wpc": [clean(x) for x in np.atleast_1d(wpc)],
            "pm": [clean(x) for x in np.atleast_1d(pm)],
            "wgc": [clean(x) for x in np.atleast_1d(wgc)],
            "gm_residual": [clean(residual(L, w, dt)) if w and w > 0 else None
                            for w in np.atleast_1d(wpc)],
            "phase_crossovers": phase,
            "gain_crossovers": gain,
            "closed_loop_stable": stable,
            "ms": ms,
            "ms_freq": ms_freq,
        })
    with open(OUT, "w") as f:
        json.dump({"generator": "tests/golden/gen_discrete.py",
                   "python_control": control.__version__,
                   "sampled": sampled_out, "loops": loops_out,
                   "responses": responses()}, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
