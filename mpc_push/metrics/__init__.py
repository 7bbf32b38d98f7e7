"""Numbers from a logged run."""

from mpc_push.metrics.compute import compute_metrics, role_swaps, settling_time, slip_metrics

__all__ = ["compute_metrics", "role_swaps", "settling_time", "slip_metrics"]
