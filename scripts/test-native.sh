#!/usr/bin/env bash
# The C++ suite built for this machine's CPU (-march=native: AVX/AVX2/AVX-512 where present), in
# its own tree build/native. Guards the Eigen ABI pin: Debian's Orocos KDL is built for baseline
# x86-64 (16-byte Eigen alignment) and an AVX build would otherwise align Eigen's heap blocks to 32
# or 64 bytes and crash where one side allocates and the other reads or frees (see
# cmake/rrnnDependencies.cmake). Called by scripts/test.sh; needs scripts/setup.sh to have run once.
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="$PWD/.venv/bin:$PATH"
jobs=$(nproc 2>/dev/null || echo 2)

cmake -S . -B build/native -G Ninja -DBUILD_TESTING=ON -DRRNN_BUILD_BENCHMARKS=ON \
  -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_FLAGS=-march=native
cmake --build build/native -j "$jobs"
ctest --test-dir build/native --output-on-failure -j "$jobs"
# The benchmark binaries link KDL's solvers next to rrnn's kernels: run each once, briefly.
build/native/cpp/benchmarks/bench_kinematics --benchmark_min_time=0.01 >/dev/null
