#!/bin/sh
# Generates the Python stubs of waterbed.v1 from the proto (needs grpcio-tools:
# `pip install -r requirements.txt`). Output: ./gen/waterbed/v1/*_pb2*.py
set -e
here=$(dirname "$0")
mkdir -p "$here/gen"
python3 -m grpc_tools.protoc -I "$here/../../proto" \
  --python_out="$here/gen" --grpc_python_out="$here/gen" \
  "$here/../../proto/waterbed/v1/waterbed.proto"
