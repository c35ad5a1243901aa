#!/usr/bin/env python3
"""One JSON between the doors, checked with Google's own protobuf library.

Each example job is sent unchanged to a running service
(`json_format.ParseDict` into the request, the RPC, then
`json_format.MessageToDict(reply, always_print_fields_with_no_presence=True)`)
and run through the CLI (`waterbed <command> FILE`); the two JSON documents
must be equal, wall times aside. tests/dialect.rs checks the same in Rust
with prost-reflect; this script checks it with the reference
implementation. Run `waterbed serve` and `./generate.sh` first:

    python3 same_json.py [--addr 127.0.0.1:50051] [--waterbed target/release/waterbed]

Exit 0 when every example agrees; otherwise the first difference is printed.
"""
import argparse
import json
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, "..", ".."))
sys.path.insert(0, os.path.join(HERE, "gen"))

import grpc  # noqa: E402
from google.protobuf import json_format  # noqa: E402
from waterbed.v1 import waterbed_pb2 as pb  # noqa: E402
from waterbed.v1 import waterbed_pb2_grpc as rpc  # noqa: E402

TIMES = {"elapsed_ms", "socp_ms", "stability_ms"}

# (example file, RPC, request type, CLI arguments)
UNARY = [
    ("docs/examples/analyze.json", "Analyze", pb.AnalyzeRequest, ["analyze"]),
    ("docs/examples/grpc/analyze.json", "Analyze", pb.AnalyzeRequest, ["analyze"]),
    ("docs/examples/design.json", "Design", pb.DesignRequest, ["design"]),
    ("docs/examples/grpc/fit_cloud.json", "FitCloud", pb.FitCloudRequest, ["limit", "fit-cloud"]),
    ("docs/examples/grpc/fit_prototype.json", "FitPrototype", pb.FitPrototypeRequest,
     ["limit", "fit-prototype"]),
]


def timeless(v):
    if isinstance(v, dict):
        return {k: timeless(x) for k, x in v.items() if k not in TIMES}
    if isinstance(v, list):
        return [timeless(x) for x in v]
    return v


def as_dict(msg):
    return json_format.MessageToDict(msg, always_print_fields_with_no_presence=True)


def cli(waterbed, args, path):
    out = subprocess.run([waterbed, *args, path], cwd=ROOT, capture_output=True, check=True)
    return json.loads(out.stdout)


def first_difference(a, b, path=""):
    if type(a) is not type(b):
        return f"{path}: {a!r} vs {b!r}"
    if isinstance(a, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                return f"{path}.{k}: only in {'the CLI' if k in a else 'the reply'}"
            d = first_difference(a[k], b[k], f"{path}.{k}")
            if d:
                return d
        return None
    if isinstance(a, list):
        if len(a) != len(b):
            return f"{path}: {len(a)} vs {len(b)} entries"
        for i, (x, y) in enumerate(zip(a, b)):
            d = first_difference(x, y, f"{path}[{i}]")
            if d:
                return d
        return None
    return None if a == b else f"{path}: {a!r} vs {b!r}"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--addr", default="127.0.0.1:50051")
    ap.add_argument("--waterbed", default=os.path.join(ROOT, "target", "release", "waterbed"))
    args = ap.parse_args()
    stub = rpc.WaterbedServiceStub(grpc.insecure_channel(args.addr))
    failures = 0
    for path, method, request_type, command in UNARY:
        with open(os.path.join(ROOT, path)) as f:
            request = json_format.ParseDict(json.load(f), request_type())
        reply = as_dict(getattr(stub, method)(request))
        report = cli(args.waterbed, command, path)
        report.pop("trace", None)  # the one field only the CLI carries
        d = first_difference(timeless(report), timeless(reply))
        print(f"{path} ({method}): {'same' if d is None else 'DIFFERENT at ' + d}")
        failures += d is not None
    path = "docs/examples/grpc/envelope.json"
    with open(os.path.join(ROOT, path)) as f:
        request = json_format.ParseDict(json.load(f), pb.EnvelopeRequest())
    cases, summary = [], None
    for event in stub.Envelope(request):
        if event.HasField("case"):
            cases.append(as_dict(getattr(event, "case")))
        else:
            summary = as_dict(event.summary)
    cases.sort(key=lambda c: c["index"])
    d = first_difference(timeless(cli(args.waterbed, ["envelope", "-q"], path)),
                         timeless({"cases": cases, "summary": summary}))
    print(f"{path} (Envelope): {'same' if d is None else 'DIFFERENT at ' + d}")
    failures += d is not None
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
