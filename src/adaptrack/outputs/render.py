"""matplotlib rendering of :class:`~adaptrack.outputs.figure_spec.FigureSpec` objects (Agg, PNG bytes).

matplotlib is imported inside :func:`render_matplotlib` only, so the rest of the toolkit does not
need it.
"""

from __future__ import annotations

import io
import re
import textwrap

import numpy as np

from adaptrack.outputs.figure_spec import FigureSpec, PanelSpec

__all__ = ["log_axis", "png_bytes", "render_matplotlib"]


_WIDTH = 10.5  # in
_LEFT, _RIGHT = 1.05, 2.75  # in: y labels; the legends sit right of the axes
_GAP_IN = 0.42  # in between panels: room for every panel's own time tick labels
_CAPTION_CHARS = 175  # characters per caption line at 7.5 pt across the figure's width
_SUPERSCRIPT = str.maketrans("0123456789-", "\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079\u207b")
_MATHTEXT_POWER = re.compile(r"^\$\\mathdefault\{(?:(?P<m>[0-9.]+)\\times)?(?P<b>10)\^\{(?P<e>-?[0-9]+)\}\}\$$")


def unicode_power(label: str) -> str:
    r"""``"$\mathdefault{10^{-4}}$"`` as ``"10⁻⁴"`` (``"2×10⁻⁴"``): the same label without mathtext.

    matplotlib's log-axis labels are mathtext, whose parser costs ~20 ms per new label; the
    superscript digits of the default font draw the same power as plain text. Any other
    label is returned unchanged.
    """
    match = _MATHTEXT_POWER.match(label)
    if match is None:
        return label
    mantissa = f"{match['m']}\u00d7" if match["m"] else ""
    return f"{mantissa}10{match['e'].translate(_SUPERSCRIPT)}"


def _unicode_log_formatter():
    """A log-axis tick formatter like matplotlib's, drawing powers as plain text."""
    from matplotlib.ticker import LogFormatterSciNotation

    class UnicodeLogFormatter(LogFormatterSciNotation):
        def __call__(self, x, pos=None):
            return unicode_power(super().__call__(x, pos))

    return UnicodeLogFormatter()


def render_matplotlib(spec: FigureSpec):
    """Draw one figure with matplotlib; returns the ``matplotlib.figure.Figure``.

    Every panel gets its own legend (right of the axes, so it hides no data), payload events
    are dotted vertical lines on every panel and labelled on the top one, and the x range
    starts slightly before 0 so that an event at t = 0 stays visible.
    """
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
        matplotlib.use("Agg", force=True)
    from matplotlib.figure import Figure

    rows = len(spec.panels)
    top_in = 0.75 + (0.18 if spec.caption else 0.0) + (0.2 if spec.events else 0.0)
    # a panel is tall enough for its legend (about 0.13 in per entry)
    heights = [max(1.75, 0.135 * sum(1 for tr in p.traces if tr.label and tr.legend) + 0.35) for p in spec.panels]
    height = sum(heights) + _GAP_IN * (rows - 1) + top_in + 0.5
    fig = Figure(figsize=(_WIDTH, height))
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False, gridspec_kw={"height_ratios": heights})[:, 0]
    fig.subplots_adjust(
        left=_LEFT / _WIDTH,
        right=1 - _RIGHT / _WIDTH,
        top=1 - top_in / height,
        bottom=0.5 / height,
        hspace=_GAP_IN * rows / max(sum(heights), 1e-9),
    )
    fig.suptitle(spec.title, y=1 - 0.1 / height, va="top", fontsize=11)
    if spec.caption:
        # wrapped here, not by matplotlib's wrap=True (which measures the text once per word)
        fig.text(
            0.5,
            1 - 0.42 / height,
            textwrap.fill(spec.caption, _CAPTION_CHARS),
            ha="center",
            va="top",
            fontsize=7.5,
            color="0.3",
        )
    t_max = max((float(np.nanmax(tr.x)) for p in spec.panels for tr in p.traces if tr.x.size), default=1.0)
    for ax, panel in zip(axes, spec.panels):
        for tr in panel.traces:
            ax.plot(
                tr.x,
                tr.y,
                color=tr.color,
                lw=tr.width,
                ls="--" if tr.dash else "-",
                label=tr.label if tr.label and tr.legend else "_nolegend_",
                alpha=0.9 if tr.role != "desired" else 1.0,
            )
        y_range = log_axis(panel)
        if y_range is not None:
            ax.set_yscale("log")
            ax.yaxis.set_major_formatter(_unicode_log_formatter())
            ax.set_ylim(*y_range)
        elif panel.y_range is not None:
            ax.set_ylim(*panel.y_range)
        ax.set_ylabel(_wrap_label(panel.ylabel), fontsize=8)
        # every panel labels its time ticks (sharex hides all but the bottom one's): a reader of
        # a middle panel reads the time there, not six panels down
        ax.tick_params(labelsize=7.5, labelbottom=True)
        ax.grid(True, alpha=0.3, lw=0.5)
        for ev in spec.events:
            ax.axvline(ev.time, color="0.35", ls=":", lw=1.1)
        if panel.note:  # in the right margin, below the legend: a note never hides data
            ax.text(
                1.01,
                0.0,
                textwrap.fill(panel.note, 48),
                transform=ax.transAxes,
                fontsize=6.5,
                color="0.25",
                va="bottom",
                ha="left",
            )
        if any(tr.label and tr.legend for tr in panel.traces):
            ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False, borderaxespad=0.0)
    axes[0].set_xlim(-0.01 * t_max, t_max * 1.005)
    for ev in spec.events:
        axes[0].annotate(
            ev.label,
            xy=(ev.time, 1.0),
            xycoords=("data", "axes fraction"),
            xytext=(2, 3),
            textcoords="offset points",
            fontsize=7,
            color="0.2",
            rotation=0,
            va="bottom",
        )
    axes[-1].set_xlabel(spec.xlabel, fontsize=8.5)
    return fig


def log_axis(panel: PanelSpec) -> tuple[float, float] | None:
    """The y range of a log panel, or ``None`` when a linear axis reads better.

    The range runs from the smallest positive value of the data to the largest, with a margin:
    an exact zero (||s|| at t = 0 on the desired trajectory) is a gap, not a floor, and a tiny
    value is the data's own (an exact model's 1e-12 error stays in view). Data within one
    decade is drawn on a linear axis instead (a log axis would label no tick).
    """
    if not panel.log:
        return None
    values = [tr.y[np.isfinite(tr.y) & (tr.y > 0)] for tr in panel.traces if tr.y.size]
    values = [v for v in values if v.size]
    if not values:
        return None
    hi = max(float(v.max()) for v in values)
    lo = min(float(v.min()) for v in values)
    if hi < 10.0 * lo:
        return None
    return lo / 1.6, hi * 1.6


def _wrap_label(label: str, width: int = 24) -> str:
    """A long "quantity [unit]" label on two lines: the panels are short."""
    if len(label) <= width or " [" not in label:
        return label
    head, unit = label.rsplit(" [", 1)
    return f"{head}\n[{unit}"


#: zlib level of the PNGs: 3 compresses ~40 % faster than PIL's default 6, files ~5 % larger.
PNG_COMPRESS_LEVEL = 3


def png_bytes(fig, dpi: int = 100) -> bytes:
    """PNG of a matplotlib figure (no timestamp metadata, so equal figures give equal bytes)."""
    buffer = io.BytesIO()
    fig.savefig(
        buffer, format="png", dpi=dpi, metadata={"Software": None}, pil_kwargs={"compress_level": PNG_COMPRESS_LEVEL}
    )
    return buffer.getvalue()
