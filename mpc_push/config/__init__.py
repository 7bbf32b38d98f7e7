"""Configuration files: strict YAML in, validated frozen models out, file:line errors.

One concept per module: :mod:`~mpc_push.config.safe_yaml` (the strict reader),
:mod:`~mpc_push.config.names` (the name rule), :mod:`~mpc_push.config.walk`
(a schema walked alongside raw data), :mod:`~mpc_push.config.diagnostics`
(pydantic errors -> one ConfigError, "did you mean"),
:mod:`~mpc_push.config.overrides` (``--set``), the two schemas,
:mod:`~mpc_push.config.scenario` and :mod:`~mpc_push.config.sweep`, and
:mod:`~mpc_push.config.kinds` (which of the two a file is).
"""
