# Optional: `pip install pre-commit && pre-commit install` runs the checks of scripts/lint.sh on
# the files of each commit. Local hooks use the tools scripts/setup.sh installed (ruff in ./.venv,
# clang-format from apt), so nothing is downloaded and the versions are the ones CI uses.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format --check
        entry: .venv/bin/ruff format --check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: clang-format
        name: clang-format --dry-run -Werror
        entry: clang-format --dry-run -Werror
        language: system
        types_or: [c++, c]
