"""Experiments: a scenario run end to end (runner), grids of them (sweep), their files (outputs)."""
