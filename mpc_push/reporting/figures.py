"""Figure style shared by every report: matplotlib on the Agg backend, a paper's column width.

Conventions every figure follows (display only; no physics here):

* Legends sit outside the data (right of the axes or below the figure): :func:`legend_outside`.
* A curve that leaves the others' range by more than :data:`OFF_SCALE` times is
  clipped and named on the panel, so one diverged run does not flatten the
  rest: :func:`clip_off_scale`.
* Every figure is saved as PNG (embedded in the HTML report) and SVG next to
  it (vector, for papers): :func:`save`; compare's figures with their layout
  computed once and the page at the figure's size: :func:`render_laid_out`.
* Units are SI (lengths in m), as in the metric registry.
* Sweep axes are labelled from the scenario schema's field descriptions
  (name and unit), with the key path: :func:`key_label`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from io import BytesIO
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

COLUMN_WIDTH_IN = 3.5  # a paper's column width [inch]
FORMATS = ("png", "svg")
"""Every figure is written in these formats (same stem)."""
OFF_SCALE = 10.0
"""A curve whose peak exceeds this many times the largest peak of the others is clipped."""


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
            "svg.fonttype": "none",  # SVG text stays text
            "svg.hashsalt": "mpc-push",  # stable ids: the same figure gives the same file
        }
    )
    return plt


def save(fig: Any, png: Path) -> list[Path]:
    """Write ``fig`` (``layout="constrained"``) as ``png`` and an SVG with the same stem; close it.

    Rendered by :func:`render_laid_out` (laid out once, the figure's own page);
    returns both paths.
    """
    paths = [png.with_suffix(f".{ext}") for ext in FORMATS]
    files = render_laid_out(fig, png.stem)
    for p in paths:
        p.write_bytes(files[p.name])
    return paths


def render_laid_out(fig: Any, stem: str) -> dict[str, bytes]:
    """``fig`` (a figure with ``layout="constrained"``) in every format as ``{stem.<ext>: bytes}``; closes it.

    The layout is computed once, in the PNG's draw (the raster renderer at the
    PNG's resolution), and kept for the SVG.  The page is the figure's size:
    the constrained layout already keeps titles, labels and legends outside
    the axes inside it, so no ``bbox_inches="tight"`` (which draws each figure
    twice more).
    """
    plt = pyplot()
    out = {}
    try:
        for ext in FORMATS:  # PNG first: its draw lays the figure out
            buf = BytesIO()
            fig.savefig(buf, format=ext, metadata=_metadata(Path(f"x.{ext}")))
            fig.set_layout_engine("none")  # keep what the first draw laid out
            out[f"{stem}.{ext}"] = buf.getvalue()
    finally:
        plt.close(fig)
    return out


def _metadata(path: Path) -> dict[str, Any]:
    """No creation date in the files (reproducible bytes)."""
    return {"Date": None} if path.suffix == ".svg" else {}


def legend_outside(ax: Any, **kwargs: Any) -> Any:
    """The legend of ``ax`` to the right of its axes, outside the data."""
    opts = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "borderaxespad": 0.0, "frameon": False}
    return ax.legend(**{**opts, **kwargs})


def clip_off_scale(ax: Any, peaks: Mapping[str, float], lows: Mapping[str, float], unit: str) -> list[str]:
    """Clip the y axis of ``ax`` to the curves that stay in range; note the others on the panel.

    ``peaks``/``lows``: each curve's largest and smallest value.  A curve is
    off scale when its largest magnitude exceeds :data:`OFF_SCALE` times the
    largest magnitude of the remaining curves (and that is not 0).  Returns
    the names of the clipped curves.
    """
    mags = {k: max(abs(peaks[k]), abs(lows[k])) for k in peaks if math.isfinite(peaks[k] + lows[k])}
    order = sorted(mags, key=lambda k: mags[k], reverse=True)
    clipped: list[str] = []
    for i in range(min(len(order) - 1, len(order) // 2)):  # the fewest curves, never a majority
        rest = max(mags[k] for k in order[i + 1 :])
        if rest > 0 and mags[order[i]] > OFF_SCALE * rest:
            clipped = order[: i + 1]
            break
    if not clipped:
        return []
    kept = [k for k in mags if k not in clipped]
    lo, hi = min(lows[k] for k in kept), max(peaks[k] for k in kept)
    pad = 0.1 * (hi - lo or abs(hi) or 1.0)
    ax.set_ylim(lo - pad, hi + pad)
    note = "\n".join(f"clipped: {k} (|peak| {mags[k]:.2g} {unit})" for k in clipped)
    text = ax.text(
        0.02, 0.96, note, transform=ax.transAxes, ha="left", va="top", fontsize=5, color="#b00000", zorder=5
    )
    text.set_in_layout(False)
    text.set_bbox({"facecolor": "white", "alpha": 0.8, "edgecolor": "none", "pad": 1})
    return clipped


def log_ticks(ax: Any, scale: str, linthresh: float | None = None) -> None:
    """At most ~6 labelled decades on a log (or symlog) y axis, so tick labels never collide.

    On symlog, 0 is labelled and the decades start one above ``linthresh``.
    """
    from matplotlib.ticker import FixedLocator, LogLocator, NullLocator

    if scale == "log":
        ax.yaxis.set_major_locator(LogLocator(numticks=6))
        return
    lo, hi = ax.get_ylim()
    if linthresh is None or hi <= 0:
        return
    first = math.floor(math.log10(linthresh)) + 1
    last = math.ceil(math.log10(hi))
    decades = list(range(first, last + 1))
    step = max(1, math.ceil(len(decades) / 5))
    ticks = [0.0] + [10.0**k for k in decades[::-1][::step][::-1]]
    ax.yaxis.set_major_locator(FixedLocator(ticks))
    ax.yaxis.set_minor_locator(NullLocator())


_UNIT = re.compile(r"^(?P<name>[^\[\],]*?)\s*\[(?P<unit>[^\]]+)\]")


def key_label(key: str, tree: Any = None) -> str:
    """A scenario key path as an axis label: the schema's name and unit, then the key.

    ``plant.params.mo`` -> ``object mass [kg] (plant.params.mo)``, from the
    field's description in :mod:`mpc_push.config.scenario` (and the value
    objects it holds).  ``tree``: the scenario as data, to resolve a
    controller's settings by its ``type``.  A key the schema does not describe
    is returned as it is.
    """
    from mpc_push.config.scenario import Scenario
    from mpc_push.config.walk import fields_by_key, model_at

    parts = tuple(int(p) if p.isdigit() else p for p in key.split("."))
    model = model_at(Scenario, parts[:-1], tree if tree is not None else {})
    info = fields_by_key(model).get(str(parts[-1])) if model is not None else None
    desc = (info.description or "") if info is not None else ""
    m = _UNIT.match(desc)
    if m and m.group("name"):
        return f"{m.group('name')} [{m.group('unit')}] ({key})"
    if desc and len(desc) <= 6:  # a bare unit, e.g. 'm'
        return f"{parts[-1]} [{desc}] ({key})"
    return key


def series_range(values: ArrayLike) -> tuple[float, float]:
    """(smallest, largest) finite value of ``values``; (nan, nan) if none."""
    import numpy as np

    arr = np.asarray(values, dtype=float)
    arr = arr[np.isfinite(arr)]
    return (float(arr.min()), float(arr.max())) if arr.size else (math.nan, math.nan)
