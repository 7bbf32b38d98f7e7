"""Configuration: strict YAML, the scenario schema, ``--set`` overrides, file:line errors."""
