"""PNG plots of a run: tracking, tracking error, torques, estimates against the truth.

matplotlib is imported here only (Agg backend), so the rest of the toolkit does not need it.
"""

from __future__ import annotations

import io

import numpy as np

__all__ = ["render_plots"]

_MAX_ESTIMATE_PANELS = 12


def _figure(rows: int, title: str):
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    height = 1.9 * rows + 1.2
    fig, axes = plt.subplots(rows, 1, figsize=(9, height), sharex=True, squeeze=False)
    # Fixed margins in inches (title, x label, two-line y labels): matplotlib's tight_layout
    # would draw every figure twice to measure them, a third of the plotting time.
    fig.subplots_adjust(left=1.1 / 9, right=1 - 0.25 / 9, top=1 - 0.55 / height, bottom=0.55 / height,
                        hspace=0.25 * 1.9 / 1.5)
    fig.suptitle(title, y=1 - 0.12 / height, va="top")
    return fig, axes[:, 0]


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110, metadata={"Software": None})
    plt.close(fig)
    return buffer.getvalue()


def _events(ax, times) -> None:
    for t in times:
        ax.axvline(t, color="0.4", linestyle=":", linewidth=1)


def render_plots(outcome, which) -> dict[str, bytes]:
    """Render the requested plots; returns ``{file name: PNG bytes}``.

    Args:
        outcome: A :class:`~adaptrack.runner.RunOutcome`.
        which: Subset of ``["tracking", "error", "torque", "estimates"]``.
    """
    main = outcome.main
    joints = main.joint_names
    name = outcome.prepared.file.name
    out: dict[str, bytes] = {}
    panels = {
        "tracking": ("tracking.png", "tracking", "q", "[rad]"),
        "error": ("error.png", "tracking error e = q - q_d", "e", "[rad]"),
        "torque": ("torque.png", "joint torques", "tau", "[N m]"),
    }
    for key, (filename, title, signal, unit) in panels.items():
        if key not in which:
            continue
        fig, axes = _figure(len(joints), f"{name}: {title}")
        for j, ax in enumerate(axes):
            if key == "tracking":
                ax.plot(main.time, main.q_d[:, j], "k-", lw=1.2, label="desired")
            for label, result in outcome.results.items():
                style = "--" if key == "tracking" else "-"
                ax.plot(result.time, getattr(result, signal)[:, j], style, lw=1.0, label=label)
            ax.set_ylabel(f"{joints[j]}\n{unit}")
            _events(ax, main.event_times)
        axes[0].legend(loc="upper right", fontsize=8)
        axes[-1].set_xlabel("time [s]")
        out[filename] = _png(fig)
    if "estimates" in which and main.theta_hat is not None:
        index = _chosen_parameters(main)
        fig, axes = _figure(len(index), f"{name}: estimates (solid) and true values (dashed)")
        for ax, i in zip(axes, index):
            ax.plot(main.time, main.theta_hat[:, i], lw=1.2)
            ax.plot(main.time, main.theta_true[:, i], "k--", lw=1.0)
            ax.set_ylabel(main.parameter_names[i], fontsize=8)
            _events(ax, main.event_times)
        axes[-1].set_xlabel("time [s] (dotted: payload events)")
        out["estimates.png"] = _png(fig)
    return out


def _chosen_parameters(result) -> list[int]:
    """All estimates when few; else those whose truth or estimate moves the most."""
    p = result.theta_hat.shape[1]
    if p <= _MAX_ESTIMATE_PANELS:
        return list(range(p))
    spread = np.abs(result.theta_hat[-1] - result.theta_hat[0]) + np.ptp(result.theta_true, axis=0)
    return sorted(np.argsort(spread)[::-1][:_MAX_ESTIMATE_PANELS].tolist())
