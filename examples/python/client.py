#!/usr/bin/env python3
"""A small Python client of the waterbed gRPC service.

Run `waterbed serve` (or `cargo run --release -- serve`), generate the stubs
with `./generate.sh`, then:

    python3 client.py [--addr 127.0.0.1:50051]

It analyses the X-29-class demo loop (short-period airframe with p_u ≈ 3.1
rad/s, the Eq. 13 actuator, a 50 rad/s gyro lag, 25 ms delay, PI + lead),
streams a design of its controller with live progress, and asks for Stein's
estimate with the plant's floors.
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "gen"))

import grpc  # noqa: E402
from waterbed.v1 import waterbed_pb2 as pb  # noqa: E402
from waterbed.v1 import waterbed_pb2_grpc as rpc  # noqa: E402


def poly_mul(a, b):
    out = [0.0] * (len(a) + len(b) - 1)
    for i, x in enumerate(a):
        for j, y in enumerate(b):
            out[i + j] += x * y
    return out


def plant():
    """Actuator (Eq. 13), airframe (Eq. 9), gyro lag, delay — in series."""
    act_den = poly_mul(poly_mul([1.0, 20.2], [1.0, 2 * 0.736 * 71.4, 71.4**2]), [1.0, 144.9])
    act = pb.Block(tf=pb.Tf(num=[0.885 * 20.2 * 71.4**2 * 144.9], den=act_den))
    airframe = pb.Block(short_period=pb.ShortPeriod(
        z_alpha=-1.2, z_q=0.0, m_alpha=18.0, m_q=-1.0, z_delta=-0.15, m_delta=25.0,
        output=pb.PITCH_OUTPUT_Q))
    gyro = pb.Block(tf=pb.Tf(num=[1.0], den=[1.0 / 50.0, 1.0]))
    return [act, airframe, gyro, pb.Block(delay=0.025)]


def pi_lead2(kp, ki, z, p):
    lead_n, lead_d = [1.0 / z, 1.0], [1.0 / p, 1.0]
    num = poly_mul(poly_mul([kp, ki], lead_n), lead_n)
    den = poly_mul(poly_mul([1.0, 0.0], lead_d), lead_d)
    return pb.Block(tf=pb.Tf(num=num, den=den))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--addr", default="127.0.0.1:50051")
    args = ap.parse_args()
    stub = rpc.WaterbedServiceStub(grpc.insecure_channel(args.addr))

    loop = pb.Loop(blocks=[pi_lead2(0.18, 1.9, 12.0, 60.0)] + plant())
    report = stub.Analyze(pb.AnalyzeRequest(
        loop=loop, limits=pb.AnalyzeLimits(actuator_bandwidth=20.2, structural_mode=70.0,
                                           sample_rate_hz=40.0)), timeout=10)
    print(f"hand-tuned loop: stable={report.closed_loop_stable} M_s={report.ms:.4f} "
          f"Stein's M_s={report.limit.stein_ms:.4f}")
    for gm in report.gain_margins:
        if gm.critical:
            side = pb.MarginSide.Name(gm.side)
            print(f"  gain margin {gm.db:+.2f} dB at {gm.freq:.3f} rad/s ({side})")

    request = pb.DesignStreamRequest(
        plant=pb.Loop(blocks=plant()),
        limits=pb.DesignLimits(bandwidth_cap=6.5, actuator_bandwidth=20.2),
        design=pb.DesignSection(
            controller=pb.ControllerSpec(structure=pb.STRUCTURE_PI_LEAD2,
                                         lead_zero=pb.Range(lo=0.5, hi=30.0)),
            omega_1=2.0))
    for event in stub.DesignStream(request, timeout=60):
        if event.HasField("progress"):
            p = event.progress
            print(f"  iteration {p.index:3d}: best M_s {p.ms:.4f} ({p.elapsed_ms:.1f} ms)")
        else:
            r = event.report
            c = r.controller
            print(f"designed: kp={c.kp:.4f} ki={c.ki:.4f} lead {c.lead_zero:.3f}/{c.lead_pole:.3f} "
                  f"rad/s, M_s={r.ms:.4f} in {r.elapsed_ms:.1f} ms")

    lim = stub.Limit(pb.LimitRequest(omega_1=2.0, omega_a=20.2, plant=pb.Loop(blocks=plant())))
    print(f"Stein: p_u={lim.p_u:.4f} rad/s -> M_s={lim.stein_ms:.4f}; "
          f"floor M_s >= {lim.floor.ms_floor:.4f} ({lim.floor.ms_theorem})")

    try:
        stub.Analyze(pb.AnalyzeRequest(loop=pb.Loop(blocks=[pb.Block(tf=pb.Tf(num=[1.0], den=[0.0]))])))
    except grpc.RpcError as e:
        print(f"bad input -> {e.code().name}: {e.details()}")


if __name__ == "__main__":
    main()
