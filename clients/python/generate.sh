#!/usr/bin/env bash
# Regenerates the checked-in gRPC stubs (src/praxis/v1) from proto/; needs grpcio-tools.
# tests/test_files.py fails while they differ from what proto/ generates.
set -euo pipefail
cd "$(dirname "$0")"
python3 -m grpc_tools.protoc -I ../../proto --python_out=src --grpc_python_out=src --pyi_out=src ../../proto/praxis/v1/control.proto
