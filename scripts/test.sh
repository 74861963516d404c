#!/usr/bin/env bash
# The project's test command: installs what the tests need when it is missing, then runs
# every test (unit, doc and integration) in release mode.
#   bash scripts/test.sh                 # the default suite (~12 minutes on 2 cores, build included)
#   bash scripts/test.sh -- --ignored    # extra cargo test arguments pass through
set -euo pipefail
cd "$(dirname "$0")/.."

# The cross-checks (tests/crosscheck.rs) run the peers themselves: Debian's LIGGGHTS
# and YADE. A missing peer is installed here, never skipped by a test.
missing=()
command -v liggghts >/dev/null 2>&1 || missing+=(liggghts)
command -v yade >/dev/null 2>&1 || missing+=(yade)
if [ ${#missing[@]} -gt 0 ]; then
  echo "installing ${missing[*]} (Debian packages) for the cross-checks"
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi

# h5py and numpy read the HDF5 snapshots in tests/outputs.rs (the writer is pure Rust,
# so no system HDF5 library is needed); matplotlib draws the cross-check and fit plots;
# scipy fits JC-p independently in tests/calibration.rs (tests/py/fit_scipy.py);
# ansys-dyna-core's keyword deck reads the LS-DYNA card back in tests/lsdyna.rs
# (tests/py/read_keyword.py).
if ! python3 -c 'import h5py, numpy, matplotlib, scipy, ansys.dyna.core.lib.deck' 2>/dev/null; then
  echo "installing h5py, numpy, matplotlib, scipy and ansys-dyna-core for the output tests, plots, the fit check and the keyword reader"
  python3 -m pip install --quiet h5py numpy matplotlib scipy ansys-dyna-core
fi

cargo build --release --bins
cargo test --release "$@"
