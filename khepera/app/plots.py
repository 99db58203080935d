"""The paper's Figures 3-6 as PNG: a template and every method's lambda.

Behind the ``plot`` extra: matplotlib is imported only here, only when a
plot is asked for. Figures are drawn on their own Agg canvas
(``Figure`` + ``FigureCanvasAgg``, as :mod:`fakes.render` does), never
through pyplot, so a plot leaves the process's matplotlib backend alone (a
program that shows figures itself keeps its interactive backend).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from khepera.errors import ConfigError
from khepera.templates import template
from psl.evaluation import LABELS

if TYPE_CHECKING:
    from khepera.app.recognition import RecognitionModel
    from khepera.recording import Recording


def _figure_maker():
    """``make(rows, figsize) -> (figure, axes)``: a figure with ``rows``
    axes sharing x, on its own Agg canvas."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise ConfigError("plots need matplotlib: pip install 'khepera-psl[plot]'.") from None

    def make(rows: int, figsize: tuple[float, float]):
        fig = Figure(figsize=figsize)
        FigureCanvasAgg(fig)
        return fig, np.atleast_1d(fig.subplots(rows, 1, sharex=True))

    return make


def plot_figures(
    model: RecognitionModel, recording: Recording, traces: dict[str, np.ndarray], outdir: Path
) -> list[Path]:
    """Figure 3 (the template of ``recording``) and one figure per skill
    (Figures 4-6: the template and every method's lambda over time)."""
    make = _figure_maker()
    outdir.mkdir(parents=True, exist_ok=True)
    lam_template = template(recording, model.skills)
    t = np.array([s.t for s in recording.stages])
    written = []
    fig, axes = make(len(model.skills), (9, 1.8 * len(model.skills)))
    for index, (ax, skill) in enumerate(zip(axes, model.skills)):
        ax.plot(t, lam_template[:, index], color="black", linewidth=2)
        ax.fill_between(t, 0, lam_template[:, index], color="tab:green", alpha=0.3)
        ax.set_ylim(-0.05, 1.05)
        ax.set_ylabel(skill)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle("Figure 3: template lambda' of one test demonstration")
    fig.tight_layout()
    path = outdir / "figure3-template.png"
    fig.savefig(path, dpi=110)
    written.append(path)
    for index, skill in enumerate(model.skills):
        methods = list(traces)
        fig, axes = make(len(methods) + 1, (9, 1.5 * (len(methods) + 1)))
        axes[0].plot(t, lam_template[:, index], color="black", linewidth=2)
        axes[0].set_ylabel("template", rotation=0, ha="right")
        for ax, method in zip(axes[1:], methods):
            ax.plot(t, lam_template[:, index], color="black", linewidth=1, alpha=0.4)
            ax.plot(t, traces[method][:, index], color="tab:blue")
            ax.set_ylabel(LABELS.get(method, method), rotation=0, ha="right")
        for ax in axes:
            ax.set_ylim(-0.05, 1.05)
        axes[-1].set_xlabel("time (s)")
        fig.suptitle(f"Figure {4 + index}: responsibility signals for skill {skill!r}")
        fig.tight_layout()
        path = outdir / f"figure{4 + index}-{skill}.png"
        fig.savefig(path, dpi=110)
        written.append(path)
    return written
