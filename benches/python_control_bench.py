#!/usr/bin/env python3
"""Times python-control doing the work of `waterbed analyze` on the 10th-order
X-29-class loop with a delay in benches/data/loop10_delay.json.

    python3 benches/python_control_bench.py              # time, JSON to stdout
    python3 benches/python_control_bench.py --write-data # rewrite the loop file from KP, KI, Z, P below

The loop (our CLI format, {"loop": {"blocks": [...]}}) is: the short period of
Eq. 9 (2 states, output q), Grauer's Eq. 13 actuator
0.885*20.2*71.4^2*144.9 / ((s+20.2)(s^2 + 2*0.736*71.4 s + 71.4^2)(s+144.9))
(4 states), a rate-gyro lag 1/(s/50+1) (1), the controller
(kp s + ki)/s * ((s/z+1)/(s/p+1))^2 (1 + 2) and a pure delay of 0.025 s:
10 states plus the delay.

python-control cannot represent a delay exactly: it is replaced by the
5th-order Padé approximant control.pade(0.025, 5), so python-control works on
a 15th-order rational L (waterbed evaluates e^{-jwt} exactly). The margins of
the two therefore differ slightly at high frequency; this script is about time.

Timed (timeit, best and median of REPEAT runs, per call):
  * total: control.stability_margins(L, returnall=True) plus |S| = |1/(1+L)|
    on a 10^4-point np.logspace grid (two decades beyond the loop's slowest
    and fastest corners, as waterbed's automatic grid) and its max;
  * 10 s of the step responses of T and S at 5 ms (control.step_response
    of the Padé loop and of the loop without its delay), as the criterion
    benches step_response_10s_* time waterbed (not in the total); with
    target/release/waterbed built, the Padé response's largest error
    against waterbed's exact-delay one (refined to 1e-9);
  * the two parts separately, and control.feedback(L, 1).poles() (the
    closed-loop stability check, not in the total) and
    control.disk_margins(L, w, skew=0) (the balanced disk margin on the same
    grid, not in the total) for reference.
Building L from the JSON (ss2tf, pade, products) is not timed.
Times are printed in microseconds as JSON on stdout.
"""

import json
import math
import os
import platform
import sys
import timeit

import control
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.join(HERE, "data", "loop10_delay.json")

# Controller gains: those of `waterbed demo` (edit, then --write-data).
KP, KI, Z, P = 0.18, 1.9, 12.0, 60.0  # the demo loop (src/cli/demo.rs)
DELAY = 0.025
PADE_ORDER = 5
GRID_POINTS = 10_000
REPEAT = 7


def write_data():
    act_num = [0.885 * 20.2 * 71.4**2 * 144.9]
    act_den = np.polymul(np.polymul([1.0, 20.2], [1.0, 2 * 0.736 * 71.4, 71.4**2]), [1.0, 144.9])
    lead_num = np.polymul([1 / Z, 1.0], [1 / Z, 1.0])
    lead_den = np.polymul([1 / P, 1.0], [1 / P, 1.0])
    ctrl_num = np.polymul([KP, KI], lead_num)
    ctrl_den = np.polymul([1.0, 0.0], lead_den)
    spec = {
        "loop": {
            "blocks": [
                {
                    "short_period": {
                        "z_alpha": -1.2,
                        "z_q": 0.0,
                        "m_alpha": 18.0,
                        "m_q": -1.0,
                        "z_delta": -0.15,
                        "m_delta": 25.0,
                        "output": "q",
                    }
                },
                {"tf": {"num": list(map(float, act_num)), "den": act_den.tolist()}},
                {"tf": {"num": [1.0], "den": [1 / 50, 1.0]}},
                {"tf": {"num": ctrl_num.tolist(), "den": ctrl_den.tolist()}},
                {"delay": DELAY},
            ]
        }
    }
    os.makedirs(os.path.dirname(DATA), exist_ok=True)
    with open(DATA, "w") as f:
        json.dump(spec, f, indent=2)
        f.write("\n")
    print(f"wrote {DATA}", file=sys.stderr)


def block_tf(b):
    (kind, v), = b.items()
    if kind == "tf":
        return control.tf(v["num"], v["den"]), 0.0
    if kind == "zpk":
        zeros = [complex(*z) for z in v.get("zeros", [])]
        poles = [complex(*p) for p in v.get("poles", [])]
        return control.tf(v["gain"] * np.real(np.poly(zeros)), np.real(np.poly(poles))), 0.0
    if kind == "ss":
        d = v.get("d") or [[0.0]]
        return control.ss2tf(v["a"], v["b"], v["c"], d), 0.0
    if kind == "short_period":
        za, zq = v["z_alpha"], v.get("z_q", 0.0)
        ma, mq = v["m_alpha"], v["m_q"]
        zd, md = v.get("z_delta", 0.0), v["m_delta"]
        a = [[za, 1.0 + zq], [ma, mq]]
        b = [[zd], [md]]
        c = [[0.0, 1.0]] if v.get("output", "q") == "q" else [[1.0, 0.0]]
        return control.ss2tf(a, b, c, [[0.0]]), 0.0
    if kind == "delay":
        return None, float(v)
    raise ValueError(f"unknown block {kind}")


def build_loop(spec):
    L = control.tf([1.0], [1.0])
    tau = 0.0
    corners = []
    for b in spec["loop"]["blocks"]:
        g, t = block_tf(b)
        tau += t
        if g is not None:
            L = L * g
            corners += [abs(x) for x in np.concatenate([g.poles(), g.zeros()]) if abs(x) > 1e-12]
    if tau > 0:
        corners.append(1 / tau)
        L = L * control.tf(*control.pade(tau, PADE_ORDER))
    return L, tau, min(corners), max(corners)


def time_us(fn):
    t = timeit.Timer(fn)
    number, _ = t.autorange()
    runs = np.array(t.repeat(repeat=REPEAT, number=number)) / number * 1e6
    return {"best_us": float(runs.min()), "median_us": float(np.median(runs)), "calls_per_run": number}


def waterbed_step(spec):
    """y of waterbed's exact-delay reference step on t_step (10 s, 5 ms), or
    None when target/release/waterbed is not built."""
    import subprocess

    exe = os.path.join(os.path.dirname(HERE), "target", "release", "waterbed")
    if not os.path.exists(exe):
        return None
    job = dict(spec, time_response={"t_final": 10.0, "dt": 0.005, "max_error": 1e-9})
    out = subprocess.run([exe, "analyze", "-"], input=json.dumps(job), capture_output=True,
                         text=True, check=True).stdout
    return np.asarray(json.loads(out)["time_response"]["reference"]["y"])


DT_40HZ = 0.025


def discrete_timings():
    """python-control on docs/examples/analyze_digital.json (the loop at
    40 Hz: Tustin controller, ZOH plant with the delay as one sample), as
    benches/analysis.rs times waterbed (c2d_demo_loop_40hz,
    full_discrete_analysis_demo_40hz): sample_system of both parts, then
    stability_margins and |S| on 10^4 points uniform in theta; and the
    three closed-loop step responses over 10 s (400 samples) by
    step_response, as discrete_step_response_10s_demo_40hz times them
    (controller = the first block)."""
    sys.path.insert(0, os.path.join(os.path.dirname(HERE), "tests", "golden"))
    import gen_discrete

    blocks = dict(gen_discrete.LOOPS)["demo_40hz"]

    def sampled():
        L = None
        for b in blocks:
            part = gen_discrete.discrete_system(b)
            L = part if L is None else L * part
        return L

    L = sampled()
    z = np.exp(1j * np.linspace(1e-4, math.pi, GRID_POINTS))

    def analysis():
        return control.stability_margins(L, returnall=True), float(
            np.max(1.0 / np.abs(1.0 + L(z))))

    c = gen_discrete.discrete_system(blocks[0])
    p = gen_discrete.discrete_system(blocks[1])
    for b in blocks[2:]:
        p = p * gen_discrete.discrete_system(b)
    t = np.arange(401) * DT_40HZ
    one = control.tf([1.0], [1.0], DT_40HZ)

    def steps():
        return [control.step_response(sys_, T=t) for sys_ in
                (control.feedback(c * p, 1), control.feedback(one, c * p), control.feedback(p, c))]

    return {"sample_system": time_us(sampled), "margins_and_ms": time_us(analysis),
            "step_responses_10s": time_us(steps), "ms_grid": analysis()[1]}


def main():
    if "--write-data" in sys.argv:
        write_data()
        return
    with open(DATA) as f:
        spec = json.load(f)
    L, tau, lo, hi = build_loop(spec)
    L_rational = build_loop(
        {"loop": {"blocks": [b for b in spec["loop"]["blocks"] if "delay" not in b]}}
    )[0]
    w = np.logspace(math.log10(lo / 100), math.log10(hi * 100), GRID_POINTS)

    def margins():
        return control.stability_margins(L, returnall=True)

    def ms_grid():
        return float(np.max(1.0 / np.abs(1.0 + L(1j * w))))

    def total():
        return margins(), ms_grid()

    def cl_poles():
        return control.feedback(L, 1).poles()

    def disk():
        # python-control's balanced disk margin on the same 10^4-point grid.
        return control.disk_margins(L, w, skew=0.0)

    # 10 s of the reference and output-disturbance step responses at 5 ms
    # (2001 samples), as benches/analysis.rs times waterbed: T and S of the
    # Padé loop, and of the loop without its delay.
    t_step = np.linspace(0.0, 10.0, 2001)
    T_pade, S_pade = control.feedback(L, 1), control.feedback(1, L)
    T_rat, S_rat = control.feedback(L_rational, 1), control.feedback(1, L_rational)

    def step_pade():
        return control.step_response(T_pade, t_step), control.step_response(S_pade, t_step)

    def step_rational():
        return control.step_response(T_rat, t_step), control.step_response(S_rat, t_step)

    (gm, pm, sm, wpc, wgc, wms), ms = total()
    out = {
        "python_control_version": control.__version__,
        "numpy_version": np.__version__,
        "python_version": platform.python_version(),
        "machine": platform.machine(),
        "loop_file": os.path.relpath(DATA, os.path.dirname(HERE)),
        "rational_order": len(L.den[0][0]) - 1,
        "delay_s": tau,
        "delay_model": f"control.pade({tau}, {PADE_ORDER})",
        "grid": {"w_min": float(w[0]), "w_max": float(w[-1]), "points": GRID_POINTS},
        "total": time_us(total),
        "stability_margins": time_us(margins),
        "ms_grid": time_us(ms_grid),
        "feedback_poles_not_in_total": time_us(cl_poles),
        "disk_margins_not_in_total": time_us(disk),
        "step_response_10s_pade": time_us(step_pade),
        "step_response_10s_rational": time_us(step_rational),
        "results": {
            "gm": np.asarray(gm).tolist(),
            "wpc": np.asarray(wpc).tolist(),
            "pm": np.asarray(pm).tolist(),
            "wgc": np.asarray(wgc).tolist(),
            "ms_grid": ms,
            "closed_loop_stable": bool(np.all(cl_poles().real < 0)),
            "disk_margin_alpha": float(disk()[0]),
        },
    }
    out["discrete_40hz"] = discrete_timings()
    exact = waterbed_step(spec)
    if exact is not None:
        # How far python-control's Padé loop is from the exact delay.
        y_pade = control.step_response(T_pade, t_step).outputs
        out["results"]["step_pade_max_abs_error_vs_exact_delay"] = float(
            np.max(np.abs(np.asarray(y_pade) - exact))
        )
    json.dump(out, sys.stdout, indent=2)
    print()


if __name__ == "__main__":
    main()
