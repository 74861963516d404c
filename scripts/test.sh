#!/usr/bin/env bash
# The project's test command: installs what the tests need when it is missing, then runs
# every test (unit, doc and integration) in release mode. Usage: bash scripts/test.sh [cargo test args]
set -euo pipefail
cd "$(dirname "$0")/.."

# h5py and numpy read the HDF5 snapshots in tests/outputs.rs (the writer is pure Rust,
# so no system HDF5 library is needed).
if ! python3 -c 'import h5py, numpy' 2>/dev/null; then
  echo "installing h5py and numpy for the output tests"
  python3 -m pip install --quiet h5py numpy
fi

cargo build --release --bins
cargo test --release "$@"
