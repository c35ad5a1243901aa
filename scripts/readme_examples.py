#!/usr/bin/env python3
"""Writes the example outputs shown in README.md and docs/*.md.

Each `<!-- output: waterbed ARGS -->` marker is followed by a ```json block;
this script runs `target/release/waterbed ARGS` from the repository root
(build it first: `cargo build --release`) and replaces the block with a
selection of the report's fields (SELECT below), numbers rounded to 5
significant digits, arrays cut to the entries shown. tests/docs.rs checks
that every shown value is what the command gives, so an output that drifts
from its input fails the tests; rerun this script to refresh it.

Usage: python3 scripts/readme_examples.py
"""
import json
import pathlib
import re
import subprocess

ROOT = pathlib.Path(__file__).resolve().parent.parent
MARKER = re.compile(r"(<!-- output: (waterbed [^>]*?) -->\n```json\n)(.*?)(\n```)", re.S)

# Per subcommand: the fields to show. A dict selects keys (None: the whole
# value), an int cuts an array to that many entries (each selected by the
# dict that follows in a tuple).
SELECT = {
    "analyze": {
        "open_loop_unstable_poles": None,
        "closed_loop_stable": None,
        "stability_method": None,
        "gain_margins": (2, None),
        "phase_margins": (1, None),
        "ms": None,
        "ms_freq": None,
        "mt": None,
        "guaranteed": None,
        "disk_margins": None,
        "bode_integral": {"numeric": None, "theory": None, "relative_error": None},
        "limit": {"stein_ms": None, "achieved_ms": None, "omega_1": None,
                  "ratio": None},
        "warnings": None,
    },
    "design": {
        "controller": None,
        "ms": None,
        "ms_freq": None,
        "constraints": {"max_gain_above_cap": None, "mt": None, "verified": None},
        "analysis": {"closed_loop_stable": None, "gain_margins": (2, None),
                     "phase_margins": (1, None)},
        "limit": {"stein_ms": None, "floor": {"ms_floor": None}},
        "converged": None,
    },
}

# An analyze job with a `time_response` section: its metrics only (the
# sample arrays are left out).
TIME_RESPONSE = {
    "time_response": {
        "dt": None, "delay": None, "substeps": None, "error_estimate": None,
        "reference": {"final_value": None, "rise_time": None, "overshoot_pct": None,
                      "settling_time": None, "peak": None, "peak_time": None, "iae": None},
        "output_disturbance": {"peak": None, "settling_time": None, "iae": None},
        "input_disturbance": {"peak": None, "peak_time": None, "settling_time": None},
        "actuator": {"peak": None, "peak_time": None, "peak_rate": None},
    },
    "warnings": None,
}

# An analyze job of a discrete loop: what the unit circle says.
DISCRETE = {
    "sample_time": None,
    "closed_loop_stable": None,
    "open_loop_unstable_poles": None,
    "gain_margins": (3, None),
    "phase_margins": (1, None),
    "ms": None,
    "ms_freq": None,
    "disk_margins": None,
    "bode_integral": {"numeric": None, "theory": None, "relative_error": None,
                      "formula": None},
    "warnings": None,
}


def rounded(v):
    if isinstance(v, float):
        return float(f"{v:.5g}")
    if isinstance(v, list):
        return [rounded(x) for x in v]
    if isinstance(v, dict):
        return {k: rounded(x) for k, x in v.items()}
    return v


def select(value, spec):
    if spec is None:
        return rounded(value)
    if isinstance(spec, tuple):
        n, inner = spec
        return [select(x, inner) for x in value[:n]]
    return {k: select(value[k], s) for k, s in spec.items()}


def render(cmd):
    args = cmd.split()[1:]
    out = subprocess.run([str(ROOT / "target/release/waterbed"), *args],
                         cwd=ROOT, check=True, capture_output=True, text=True).stdout
    report = json.loads(out)
    if "time_response" in report:
        spec = TIME_RESPONSE
    elif "sample_time" in report:
        spec = DISCRETE
    else:
        spec = SELECT[args[0]]
    shown = select(report, spec)
    lines = [f' "{k}": {json.dumps(v, ensure_ascii=False)}' for k, v in shown.items()]
    return "{\n" + ",\n".join(lines) + "\n}"


def main():
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        text = path.read_text()
        new = MARKER.sub(lambda m: m.group(1) + render(m.group(2)) + m.group(4), text)
        if new != text:
            path.write_text(new)
            print(f"updated {path.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
