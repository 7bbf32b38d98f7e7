"""Reports: comparison and sweep reports, tables and figures (the only layer that imports matplotlib)."""
