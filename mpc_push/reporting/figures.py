"""Figure style shared by every report: matplotlib on the Agg backend, a paper's column width."""

from __future__ import annotations

from typing import Any

COLUMN_WIDTH_IN = 3.5  # a paper's column width [inch]


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the Agg backend with the reports' style (imported on first use)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update(
        {
            "font.size": 7,
            "axes.titlesize": 7,
            "axes.labelsize": 7,
            "legend.fontsize": 6,
            "xtick.labelsize": 6,
            "ytick.labelsize": 6,
            "lines.linewidth": 0.9,
            "figure.dpi": 200,
            "savefig.dpi": 200,
        }
    )
    return plt
