#!/usr/bin/env bash
# Set-up, step 1 of 2: installs every dependency (Debian packages as root, Python packages into
# ./.venv), builds and installs rrnn into the venv, then runs the main job.
set -euo pipefail
cd "$(dirname "$0")/.."

if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends \
    build-essential python3 python3-venv python3-dev \
    liborocos-kdl-dev liburdfdom-dev libeigen3-dev libgtest-dev libgmock-dev libbenchmark-dev \
    ccache clang-format \
    >/dev/null
fi

# Every C++ build of the two steps (the wheel, the test trees, the downstream checks) goes
# through ccache where it is installed, so scripts/test.sh recompiles only what changed;
# CCACHE_BASEDIR lets another clone of the repository hit the same cache.
if command -v ccache >/dev/null; then
  export CMAKE_CXX_COMPILER_LAUNCHER=ccache CCACHE_BASEDIR="$PWD"
  # One compiler name for every build: ccache keys on it, and the wheel's build (g++) and a
  # plain CMake tree (c++, the same compiler) would otherwise miss each other's objects.
  export CXX="${CXX:-g++}"
fi

PYTHON=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
# Build tools go into the venv so the C++ build and the wheel use the same CMake and pybind11;
# the runtime dependencies come from pyproject.toml. ruff is pinned: scripts/lint.sh must not
# start failing because a new release formats differently.
.venv/bin/python -m pip install -q "scikit-build-core>=0.10" "pybind11>=2.12" "cmake>=3.20" ninja \
  "ruff==0.17.5"
.venv/bin/python -m pip install -q --no-build-isolation ".[test,dask]"

if [ "${RRNN_SETUP_SKIP_MAIN:-0}" != 1 ]; then
  .venv/bin/rrnn simulate --path square --orders 5
fi
