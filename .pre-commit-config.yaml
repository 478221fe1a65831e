# Local checks before each commit: the same ruff lint/format and mypy that the test
# suite runs (tests/test_lint.py, tests/test_types.py).  See CONTRIBUTING.md.
#   pip install pre-commit && pre-commit install
# ruff installs from PyPI at the version pinned in pyproject's test extra (a test keeps
# the two pins equal); mypy runs from the project's own venv (it needs the package's
# dependencies and stubs), so activate .venv before committing.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        language: python
        additional_dependencies: ["ruff==0.17.7"]
        entry: ruff check --force-exclude --fix --exit-non-zero-on-fix
        types_or: [python, pyi]
        require_serial: true
      - id: ruff-format
        name: ruff format
        language: python
        additional_dependencies: ["ruff==0.17.7"]
        entry: ruff format --force-exclude
        types_or: [python, pyi]
        require_serial: true
      - id: mypy
        name: mypy (ehsvctl, config in pyproject.toml)
        language: system
        entry: python -m mypy
        pass_filenames: false
        files: ^(ehsvctl/.*\.pyi?|pyproject\.toml)$
