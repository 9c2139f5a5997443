# pre-commit (https://pre-commit.com), for those who want ./dev.sh lint's checks on every commit:
#   ./dev.sh lint            # creates .venv-lint with the pinned ruff and mypy (requirements/lint.txt)
#   pre-commit install       # pre-commit itself is yours to install (pipx install pre-commit)
# Local hooks only: they call the tools in .venv-lint, the same versions and config (pyproject.toml) as
# ./dev.sh lint and CI, so no hook downloads a second copy of a tool at another version.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: .venv-lint/bin/ruff check --force-exclude
        language: system
        types_or: [python, pyi]
        require_serial: true
      - id: ruff-format
        name: ruff format --check
        entry: .venv-lint/bin/ruff format --check --force-exclude
        language: system
        types_or: [python, pyi]
        require_serial: true
      # mypy over core/ as a whole (its config names the files: full strict, 0 findings, as ./dev.sh lint gates it)
      - id: mypy
        name: mypy core
        entry: .venv-lint/bin/mypy --python-executable .venv/bin/python
        language: system
        files: ^core/.*\.py$
        pass_filenames: false
        require_serial: true
      # mypy over the add-on at its boundary with the core (staged as Blender imports it: ./dev.sh mypy-addon)
      - id: mypy-addon
        name: mypy kasumi.addon
        entry: ./dev.sh mypy-addon
        language: system
        files: ^(addon|core)/.*\.py$
        pass_filenames: false
        require_serial: true
