#!/usr/bin/env bash
# Set-up, step 2 of 2: every test. C++ (GoogleTest via ctest, also built with -march=native), the
# installed-package check with a downstream CMake project, and Python (pytest). Needs scripts/setup.sh to have run once.
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="$PWD/.venv/bin:$PATH"
jobs=$(nproc 2>/dev/null || echo 2)

# Rebuild the Python module first so the Python tests never run against a stale build.
python -m pip install -q --no-build-isolation --no-deps .

cmake -S . -B build/ctest -G Ninja -DBUILD_TESTING=ON -DRRNN_BUILD_BENCHMARKS=ON
cmake --build build/ctest -j "$jobs"
ctest --test-dir build/ctest --output-on-failure -j "$jobs"

# The same suite built for this CPU (-march=native), which must not crash on Eigen's alignment.
bash scripts/test-native.sh

# The library as another controller would consume it: install, find_package, link, run.
rm -rf build/sdk build/embed
cmake --install build/ctest --prefix "$PWD/build/sdk" >/dev/null
cmake -S cpp/examples/embed -B build/embed -G Ninja -DCMAKE_PREFIX_PATH="$PWD/build/sdk" >/dev/null
cmake --build build/embed >/dev/null
build/embed/embed_tip_pose

python -m pytest "$@"
