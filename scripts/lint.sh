#!/usr/bin/env bash
# Style checks, changing nothing: ruff (lint rules and formatting, configured in pyproject.toml)
# on the Python, clang-format (.clang-format) on the C++. scripts/format.sh applies what they ask.
# Run by scripts/test.sh; ruff comes from ./.venv and clang-format from apt (scripts/setup.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="$PWD/.venv/bin:$PATH"

for tool in ruff clang-format; do
  if ! command -v "$tool" >/dev/null; then
    echo "lint: $tool not found; scripts/setup.sh installs it" >&2
    exit 2
  fi
done

# The files git tracks (a tree without git: every C++ source outside build/ and .venv/).
cxx_files() {
  if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then
    git ls-files -z -- '*.cpp' '*.hpp' '*.h'
  else
    find . \( -path ./build -o -path ./.venv -o -path ./.git \) -prune -o \
      \( -name '*.cpp' -o -name '*.hpp' -o -name '*.h' \) -print0
  fi
}

status=0
ruff check --quiet --output-format concise . || status=1
ruff format --check --output-format concise . || status=1
# One line per file that is not formatted (clang-format's own report quotes every line).
unformatted=0
while IFS= read -r -d '' f; do
  if ! clang-format --dry-run -Werror "$f" >/dev/null 2>&1; then
    echo "Would reformat: $f"
    unformatted=$((unformatted + 1))
  fi
done < <(cxx_files)
if [ "$unformatted" != 0 ]; then
  echo "$unformatted C++ files would be reformatted (clang-format --dry-run -Werror FILE shows how)"
  status=1
fi
if [ "$status" != 0 ]; then
  echo "lint: failed; bash scripts/format.sh fixes what can be fixed automatically" >&2
fi
exit "$status"
