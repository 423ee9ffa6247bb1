"""Figure layout in inches, so that a font of N points is N points where the report shows it.

The report's HTML page displays every figure at its size in inches (96 CSS pixels per inch,
:func:`snapcheck.report.html.render_html`), so fonts set in points here are the fonts the reader
sees. :class:`Layout` stacks panels, their colour bars and a legend under them, and sizes the
figure to what it holds.

Examples
--------
>>> lay = Layout(6.4, 3.0, colour_bar=True)
>>> _ = lay.axes[0].plot([0, 1], [0, 1], label="a line")
>>> _ = lay.legend(lay.axes[0].get_legend_handles_labels()[0])
>>> float(lay.fig.get_figwidth()), bool(3.0 + 0.75 + 0.6 < lay.fig.get_figheight() < 5.0)
(6.4, True)
"""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["Layout", "DPI", "MIN_FONT_PT", "FONT_PT", "TITLE_PT", "CSS_PX_PER_INCH"]

DPI = 150
"""Resolution of the PNG figures (dots per inch), sharp in the HTML report."""
MIN_FONT_PT = 9.0
"""Smallest text of any figure [pt], at the size the report shows it."""
FONT_PT = 9.0
"""Legends, annotations and map titles [pt]."""
TITLE_PT = 10.0
"""Panel titles [pt]."""
CSS_PX_PER_INCH = 96
"""CSS pixels per inch: the HTML page shows a figure of W inches W x 96 CSS pixels wide."""


class Layout:
    """Place a column of panels (each with an optional colour bar) and a legend under them, in inches.

    The figure's height follows from what it holds: the top margin (titles), the panels, the
    gaps, the band of the lowest panel's tick labels and x label, and the legend, whose height is
    measured with the fonts it is drawn in. Nothing overlaps and no space is wasted.

    Parameters
    ----------
    width_in : float
        Figure width [inch].
    panel_in : float or sequence of float
        Height of each panel [inch] (one value: every panel).
    n : int
        Number of panels (stacked from the top).
    top_in, gap_in, label_in, left_in, right_in : float
        Title band, gap between panels, tick-label and x-label band under the lowest panel, left
        margin and right margin (room for a colour bar's label) [inch].
    colour_bar : bool
        Give every panel a colour bar on its right.
    """

    def __init__(self, width_in, panel_in, n=1, *, top_in=0.75, gap_in=0.2, label_in=0.6, left_in=0.8,
                 right_in=0.25, colour_bar=False):
        self.width, self.n = float(width_in), int(n)
        self.panels = [float(panel_in)] * self.n if np.ndim(panel_in) == 0 else [float(h) for h in panel_in]
        self.top, self.gap, self.label, self.left, self.right = top_in, gap_in, label_in, left_in, right_in
        self.colour_bar = colour_bar
        self.fig = Figure(figsize=(self.width, self.top + sum(self.panels) + self.label + 0.2), dpi=DPI)
        FigureCanvasAgg(self.fig)
        self.axes = [self.fig.add_axes([0.1, 0.1, 0.8, 0.8]) for _ in range(self.n)]
        self.caxes = [self.fig.add_axes([0.92, 0.1, 0.02, 0.8]) for _ in range(self.n)] if colour_bar else []
        self._place(0.0)

    def _place(self, legend_in: float) -> None:
        height = self.top + sum(self.panels) + self.gap * (self.n - 1) + self.label + legend_in + 0.12
        self.fig.set_size_inches(self.width, height)
        cbar_in = 0.95 if self.colour_bar else 0.0
        w = self.width - self.left - self.right - cbar_in
        y = height - self.top
        for k, ax in enumerate(self.axes):
            y -= self.panels[k]
            ax.set_position([self.left / self.width, y / height, w / self.width, self.panels[k] / height])
            if self.colour_bar:
                x = self.left + w + 0.12
                self.caxes[k].set_position([x / self.width, y / height, 0.14 / self.width, self.panels[k] / height])
            y -= self.gap
        self.height = height

    def legend(self, handles, *, ncol=2):
        """A legend under the panels (one column when two do not fit the figure's width)."""
        if not handles:
            return None
        renderer = self.fig.canvas.get_renderer()
        for cols in (ncol, 1) if ncol > 1 else (1,):
            leg = self.fig.legend(handles=handles, loc="lower center", ncol=cols, fontsize=FONT_PT, frameon=False,
                                  handlelength=1.8, columnspacing=1.2, borderaxespad=0.2)
            box = leg.get_window_extent(renderer)
            if box.width / self.fig.dpi <= self.width - 0.1 or cols == 1:
                break
            leg.remove()
        self._place(box.height / self.fig.dpi + 0.05)
        leg.set_bbox_to_anchor((0.5, 0.06 / self.height), transform=self.fig.transFigure)
        return leg
