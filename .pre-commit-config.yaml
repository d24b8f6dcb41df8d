# pre-commit install  (then ruff and mypy run on every commit, as .ci/run runs them)
# The hooks use the project's environment (language: system): pip install -e ".[lint,test,dask]"
# so that mypy sees numpy's and casadi's types exactly as CI does. The notebooks are linted, not formatted ([tool.ruff.format] exclude).
repos:
  - repo: local
    hooks:
      - id: ruff-format
        name: ruff format
        entry: ruff format
        language: system
        types: [python]
        files: ^(drise_opt|tests|benchmarks|papers)/
      - id: ruff
        name: ruff check
        entry: ruff check
        language: system
        types: [python]
        files: ^(drise_opt|tests|benchmarks|papers|notebooks)/
      - id: mypy
        name: mypy drise_opt
        entry: mypy drise_opt
        language: system
        pass_filenames: false
        files: ^(drise_opt/.*\.py|pyproject\.toml)$
