"""The paper's mathematics: model (eq. 1-15), references, the task, the force planner (eq. 21).

Pure functions of arrays and parameters; nothing here imports a solver, a
plant, YAML or matplotlib.
"""
