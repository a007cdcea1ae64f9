#!/usr/bin/env bash
# The code built for this machine's CPU (-march=native: AVX/AVX2/AVX-512 where present), in its
# own tree build/native. Guards the Eigen ABI pin: Debian's Orocos KDL is built for baseline
# x86-64 (16-byte Eigen alignment) and an AVX build would otherwise align Eigen's heap blocks to 32
# or 64 bytes and crash where one side allocates and the other reads or frees (see
# cmake/rrnnDependencies.cmake). The programs that cross that boundary on every call run here:
# two benchmarks (KDL's FK and Jacobian solvers next to rrnn's kernels, every controller's step),
# the example and the README's program (a whole run of the controller). RRNN_NATIVE=full builds
# and runs the whole ctest suite instead. Called by scripts/test.sh in CI or with RRNN_NATIVE=1;
# needs scripts/setup.sh to have run once.
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="$PWD/.venv/bin:$PATH"
jobs=$(nproc 2>/dev/null || echo 2)

cmake -S . -B build/native -G Ninja -DBUILD_TESTING=ON -DRRNN_BUILD_BENCHMARKS=ON \
  -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_FLAGS=-march=native >/dev/null
if [ "${RRNN_NATIVE:-}" = full ]; then
  cmake --build build/native -j "$jobs"
  ctest --test-dir build/native --output-on-failure -j "$jobs"
else
  cmake --build build/native -j "$jobs" --target bench_kinematics bench_controllers \
    bench_reference bench_viability 01_track_circle readme_snippet
  ctest --test-dir build/native --output-on-failure -R '^(example_01_track_circle|readme_cpp_snippet)$'
fi
# The benchmarks that call KDL run once, briefly: its FK and Jacobian solvers next to rrnn's
# kernels, and every controller's step (the baselines' through KDL's Jacobian). The other two
# are built, so they keep compiling.
build/native/cpp/benchmarks/bench_kinematics --benchmark_min_time=0.01 >/dev/null
build/native/cpp/benchmarks/bench_controllers --benchmark_min_time=0.01 >/dev/null
