"""``python -m mpc_push``: the ``mpc-push`` command line (:mod:`mpc_push_cli.main`).

The only module of the library that imports the CLI (the import contract in
``pyproject.toml`` names this exception).
"""

from mpc_push_cli.main import main

if __name__ == "__main__":
    main()
