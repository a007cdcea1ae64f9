#!/usr/bin/env bash
# Set-up, step 2 of 2: every test. The style checks (scripts/lint.sh), C++ (GoogleTest via ctest),
# the installed package built against by downstream CMake projects, and Python (pytest, given this
# script's arguments: `-m "not slow"` skips the slowest tests while iterating). The -march=native
# build (scripts/test-native.sh) runs in CI and when RRNN_NATIVE=1. Needs scripts/setup.sh to have
# run once.
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="$PWD/.venv/bin:$PATH"
jobs=$(nproc 2>/dev/null || echo 2)
# Every C++ build below goes through ccache where it is installed (see scripts/setup.sh).
if command -v ccache >/dev/null; then
  export CMAKE_CXX_COMPILER_LAUNCHER=ccache CCACHE_BASEDIR="$PWD"
  # One compiler name for every build: ccache keys on it, and the wheel's build (g++) and a
  # plain CMake tree (c++, the same compiler) would otherwise miss each other's objects.
  export CXX="${CXX:-g++}"
fi
SECONDS=0
lap() { echo "test.sh: $1 (${SECONDS} s)"; }

# Style first, as it takes seconds; a failure fails the script after every test has run.
lint=0
bash scripts/lint.sh || lint=$?
lap "lint"

# Rebuild the Python module first so the Python tests never run against a stale build.
python -m pip install -q --no-build-isolation --no-deps .
lap "Python module"

# The benchmarks are compiled (and run briefly) in the native tree only.
cmake -S . -B build/ctest -G Ninja -DBUILD_TESTING=ON -DRRNN_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build build/ctest -j "$jobs"
ctest --test-dir build/ctest --output-on-failure -j "$jobs"
lap "C++ suite"

# Built for this CPU (-march=native), the code that shares Eigen buffers with Orocos KDL must not
# crash on Eigen's alignment. CI runs it; RRNN_NATIVE=1 locally, RRNN_NATIVE=full for every test.
if [ -n "${CI:-}" ] || [ "${RRNN_NATIVE:-0}" != 0 ]; then
  bash scripts/test-native.sh
  lap "native build"
fi

# The library as another controller would consume it: install, find_package, link, run. The
# README's own program is built the same way by tests/python/test_readme_path.py.
rm -rf build/sdk build/embed
cmake --install build/ctest --prefix "$PWD/build/sdk" >/dev/null
cmake -S cpp/examples/embed -B build/embed -G Ninja -DCMAKE_PREFIX_PATH="$PWD/build/sdk" >/dev/null
cmake --build build/embed >/dev/null
build/embed/embed_tip_pose
export RRNN_SDK_PREFIX="$PWD/build/sdk"
lap "installed package"

python -m pytest "$@"
lap "Python suite"

if [ "$lint" != 0 ]; then
  echo "test.sh: every test ran, but scripts/lint.sh failed (see its output at the top)" >&2
  exit "$lint"
fi
