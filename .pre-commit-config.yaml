# The lint part of `make test`, with the tools `make` installed in .venv: nothing is
# downloaded. Run `make` once first, then `pre-commit install` (see CONTRIBUTING.md).
# Each hook checks the whole tree, as `make test` does, so a commit passes here exactly
# when it passes there.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: .venv/bin/ruff check .
        language: system
        types_or: [python, pyi]
        pass_filenames: false
        require_serial: true
      - id: ruff-format
        name: ruff format --check
        entry: .venv/bin/ruff format --check .
        language: system
        types_or: [python, pyi]
        pass_filenames: false
        require_serial: true
      - id: mypy
        name: mypy
        # The files and strictness come from [tool.mypy] in pyproject.toml, as in `make test`.
        entry: .venv/bin/mypy
        language: system
        types_or: [python, pyi]
        pass_filenames: false
        require_serial: true
