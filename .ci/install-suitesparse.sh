#!/usr/bin/env bash
# The fast CHOLMOD wrapper, scikit-sparse, into the active environment (pip install -e '.[fast]'). It builds
# against the system's SuiteSparse (Debian's libsuitesparse-dev), and OpenBLAS replaces Debian's reference
# BLAS under it (libopenblas0-pthread: three times faster factorizations); apt, as CI runs as root.
# tests/solvers/test_linalg.py fails under CI without it, so both CHOLMOD wrappers stay tested.
# Idempotent: what is installed is left alone.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! dpkg -s libsuitesparse-dev libopenblas0-pthread >/dev/null 2>&1; then
    echo "install-suitesparse: installing Debian's libsuitesparse-dev and libopenblas0-pthread" >&2
    apt-get update -qq && apt-get install -y -qq libsuitesparse-dev libopenblas0-pthread >/dev/null
fi
if ! python -c "import sksparse.cholmod" 2>/dev/null; then
    pip install --quiet -e '.[fast]'
fi
