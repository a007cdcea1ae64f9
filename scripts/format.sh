#!/usr/bin/env bash
# Applies the style scripts/lint.sh checks, in place: ruff's safe autofixes and ruff format on the
# Python, clang-format -i on the C++. What remains (e.g. a string too long for a line) is printed
# by the final ruff check and has to be fixed by hand.
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="$PWD/.venv/bin:$PATH"

ruff check --fix --quiet . || true
ruff format --quiet .
if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then
  git ls-files -z -- '*.cpp' '*.hpp' '*.h' | xargs -0 clang-format -i
else
  find . \( -path ./build -o -path ./.venv -o -path ./.git \) -prune -o \
    \( -name '*.cpp' -o -name '*.hpp' -o -name '*.h' \) -print0 | xargs -0 clang-format -i
fi
ruff check .
