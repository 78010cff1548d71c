# What .ci/run checks before the tests, on each commit: `pre-commit install` once, then it runs by itself
# (`pre-commit run --all-files` checks the whole tree). The tests themselves stay in `.ci/run`.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: python -m ruff check src adapters tests benchmarks examples
        language: system
        pass_filenames: false
        types_or: [python, pyi, jupyter]
      - id: ruff-format
        name: ruff format --check
        entry: python -m ruff format --check src adapters tests benchmarks examples
        language: system
        pass_filenames: false
        types_or: [python, pyi, jupyter]
      - id: mypy
        name: mypy
        entry: python -m mypy
        language: system
        pass_filenames: false
        types: [python]
