# Local hooks only: each runs a tool from the project's venv (`make setup` installs the
# pinned ruff and mypy from requirements.txt), so nothing is fetched from the network.
# Install once per clone: .venv/bin/pre-commit install
# (default_install_hook_types installs the pre-commit and the commit-msg hooks together).
default_install_hook_types: [pre-commit, commit-msg]
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format
        entry: .venv/bin/ruff format --force-exclude
        language: system
        types_or: [python, pyi]
      - id: mypy
        name: mypy (the ROS-free layers, as pyproject.toml lists them)
        entry: .venv/bin/mypy
        language: system
        types_or: [python, pyi]
        pass_filenames: false
      - id: commit-subject
        name: commit subject of 72 characters or fewer
        entry: .venv/bin/python .githooks/commit_subject.py
        language: system
        stages: [commit-msg]
