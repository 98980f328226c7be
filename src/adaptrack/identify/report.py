"""Figures and the HTML page of an identification: fitted against measured torque per joint.

``fit_<log>.png``: one panel per joint, the measured (filtered) torque, the least-squares fit
and the physically consistent one, on every identification and validation log. ``report.html``:
the tables of identification.json (options, logs, residuals, base parameters with %σ, bodies,
the M(q) check) and the figures, offline, in the style of a run's page
(:func:`adaptrack.outputs.report.page`).
"""

from __future__ import annotations

import base64
import html

__all__ = ["write_figures", "write_report"]

#: Points per plotted series (every sample is in fit_<log>.csv).
PLOT_POINTS = 4000


def write_figures(result, folder, stems: list[str]) -> list[tuple[str, str]]:
    """One PNG per log; returns ``(file name, caption)`` pairs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = []
    joints = result.robot.joint_names
    for fit, stem in zip(result.fits, stems):
        n = fit.tau.shape[0]
        step = max(1, n // PLOT_POINTS)
        t = fit.processed.time[::step]
        fig, axes = plt.subplots(len(joints), 1, figsize=(9, 1.7 * len(joints) + 0.6), sharex=True, squeeze=False)
        for j, ax in enumerate(axes[:, 0]):
            ax.plot(t, fit.tau[::step, j], color="#222222", lw=1.0, label="measured (filtered)")
            ax.plot(t, fit.tau_ls[::step, j], color="#1f77b4", lw=0.9, ls="--", label="least squares")
            if fit.tau_consistent is not None:
                ax.plot(
                    t, fit.tau_consistent[::step, j], color="#d62728", lw=0.9, ls=":", label="physically consistent"
                )
            ax.set_ylabel(f"{joints[j]}\n[N m]", fontsize=8)
            ax.tick_params(labelsize=7)
        axes[0, 0].legend(fontsize=7, loc="upper right", ncol=3)
        stats = fit.stats("least_squares")
        axes[0, 0].set_title(
            f"{fit.role}: {fit.processed.log.path.name} (least squares: relative error "
            f"{100 * stats['relative_error']:.3g} %)",
            fontsize=9,
        )
        axes[-1, 0].set_xlabel("time [s]")
        fig.tight_layout()
        name = f"fit_{stem}.png"
        fig.savefig(folder.path(name), dpi=90)
        plt.close(fig)
        out.append((name, f"{fit.role} log {fit.processed.log.path.name}"))
    return out


def _table(headers, rows) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>" for row in rows)
    return f'<div class="scroll"><table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>'


def _g(v, digits=6) -> str:
    return "—" if v is None else (f"{v:.{digits}g}" if isinstance(v, float) else str(v))


def write_report(result, data: dict, folder, figures) -> None:
    """``report.html``: tables and figures (PNG inlined), no network request."""
    from adaptrack.outputs.report import page

    parts = ["<main>"]
    parts.append(
        "<h2>Options</h2>"
        + _table(
            ["option", "value"],
            [
                [
                    k,
                    _g(v)
                    if not isinstance(v, (list, dict))
                    else ", ".join(map(str, v))
                    if isinstance(v, list)
                    else str(v),
                ]
                for k, v in data["options"].items()
            ],
        )
    )
    parts.append("<h2>Processing</h2>" + _table(["step", "value"], [[k, _g(v)] for k, v in data["processing"].items()]))
    parts.append(
        "<h2>Logs</h2>"
        + _table(
            ["role", "file", "rows", "rate [Hz]", "duration [s]", "samples used", "notes"],
            [
                [
                    g["role"],
                    g["file"],
                    g["rows"],
                    _g(g["rate_hz"]),
                    _g(g["duration_s"]),
                    g["samples_used"],
                    "; ".join(g["notes"]) or g["velocities"],
                ]
                for g in data["logs"]
            ],
        )
    )
    rows = []
    for r in data["residuals"]:
        for which in ("least_squares", "consistent"):
            if which in r:
                rows.append(
                    [
                        r["role"],
                        r["log"],
                        which,
                        f"{100 * r[which]['relative_error']:.4g} %",
                        *[_g(v, 4) for v in r[which]["rmse"].values()],
                    ]
                )
    parts.append(
        "<h2>Residuals</h2><p class='note'>relative error ‖τ−τ̂‖/‖τ‖ and RMSE per joint [N m]</p>"
        + _table(["role", "log", "estimate", "relative error", *result.robot.joint_names], rows)
    )
    pd = data["mass_matrix_positive_definite"]
    parts.append(
        "<h2>M(q) positive definite</h2>"
        + _table(
            ["estimate", "configurations"], [[k, f"{v} of {pd['samples']}"] for k, v in pd.items() if k != "samples"]
        )
    )
    b = data["base"]
    parts.append(
        f"<h2>Base parameters ({b['rank']}, {b['estimator'].upper()})</h2><p class='note'>condition number "
        f"{_g(b['condition_number'], 4)} (scaled columns: {_g(b['condition_number_scaled'], 4)})</p>"
        + _table(
            ["name", "value", "σ", "%σ", "terms"],
            [
                [
                    p["name"],
                    _g(p["value"]),
                    _g(p["std"], 3),
                    _g(p["relative_std_percent"], 3),
                    " ".join(f"{c:+.4g}·{n}" for n, c in p["terms"].items()),
                ]
                for p in b["parameters"]
            ],
        )
    )
    rows = []
    for label, entry in data["bodies"].items():
        for which in ("least_squares", "consistent"):
            if which in entry:
                s = entry[which]
                rows.append(
                    [
                        label,
                        which,
                        _g(s["mass"], 5),
                        ", ".join(_g(v, 4) for v in s["com"]),
                        ", ".join(_g(s["inertia_com"][i][i], 4) for i in range(3)),
                        _g(s["pseudo_inertia_min_eigenvalue"], 3),
                        "yes" if s["physical"] else "NO",
                    ]
                )
    parts.append(
        "<h2>Bodies</h2>"
        + _table(["body", "estimate", "mass [kg]", "CoM [m]", "Ixx, Iyy, Izz about CoM", "λmin(J)", "physical"], rows)
    )
    parts.append("<h2>Fitted vs measured torque</h2>")
    for name, caption in figures:
        encoded = base64.b64encode(folder.staging.joinpath(name).read_bytes()).decode()
        parts.append(
            f"<h3>{html.escape(caption)}</h3><img alt='{html.escape(name)}' src='data:image/png;base64,{encoded}'>"
        )
    parts.append("</main>")
    rel = data["relative_error"]
    header = (
        f"<h1>Identification: {html.escape(result.robot.name)}</h1><div class='note'>estimator "
        f"{html.escape(result.estimator)}; relative error "
        + ", ".join(f"{k} {100 * v:.4g} %" for k, v in rel.items())
        + "</div>"
    )
    folder.path("report.html").write_text(page(f"identification {result.robot.name}", header, "\n".join(parts), ""))
