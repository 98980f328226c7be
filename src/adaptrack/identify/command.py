"""``adaptrack identify``: its command-line arguments and the command (called by :mod:`adaptrack.cli.main`)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["add_identify_parser", "identify_command"]


def add_identify_parser(sub) -> None:
    """``adaptrack identify``: its arguments (the command is :func:`identify_command`)."""
    p = sub.add_parser(
        "identify", help="identify an arm's dynamics from logs of (t, q, dq, tau) (docs/identification.md)"
    )
    p.add_argument("logs", nargs="+", type=Path, metavar="LOG", help="CSV or Parquet logs to identify from")
    p.add_argument("--robot", required=True, help="a robot name (`adaptrack robots`) or a URDF path")
    p.add_argument("--validate", nargs="+", type=Path, default=[], metavar="LOG", help="logs to validate on")
    p.add_argument(
        "--columns",
        default=None,
        metavar="MAP",
        help="column map 'time=t,q=pos{n},dq=vel{n},tau=effort{n}' ({joint}, {i}, {n}) or a JSON file "
        "(default: trajectory.csv's time, q_{joint}, dq_{joint}, tau_{joint})",
    )
    p.add_argument("--cutoff", type=float, default=20.0, metavar="HZ", help="low-pass cut-off, 0: none (default 20)")
    p.add_argument("--order", type=int, default=4, metavar="N", help="Butterworth order (default 4)")
    p.add_argument("--decimate", type=int, default=1, metavar="K", help="keep one sample in K (default 1)")
    p.add_argument(
        "--edge", type=int, default=None, metavar="N", help="samples dropped at each end (default: 3 fs / cutoff)"
    )
    p.add_argument(
        "--friction",
        default="viscous,coulomb,offset",
        metavar="TERMS",
        help="per-joint friction terms: viscous, coulomb, offset, or none (default all three)",
    )
    p.add_argument(
        "--coulomb-smoothing",
        type=float,
        default=None,
        metavar="V",
        help="eps [rad/s] of tanh(dq/eps) for the Coulomb column; 0: sign (default 0.02)",
    )
    p.add_argument(
        "--payload-only",
        default=None,
        metavar="FRAME",
        help="identify only a payload attached to FRAME (the arm is known)",
    )
    p.add_argument("--bodies", nargs="+", default=None, metavar="LINK", help="identify only these links")
    p.add_argument(
        "--estimator",
        default="ols",
        choices=["ols", "wls", "consistent"],
        help="least squares (ols, wls) or physically consistent (default ols)",
    )
    p.add_argument("--prior", default=None, choices=["urdf", "none"], help="consistent: regularize toward the URDF")
    p.add_argument(
        "--prior-distance",
        default="logdet",
        choices=["logdet", "euclidean"],
        help="consistent: distance to the prior (default logdet)",
    )
    p.add_argument(
        "--prior-weight", type=float, default=1e-3, metavar="W", help="consistent: its weight (default 1e-3)"
    )
    p.add_argument(
        "--mass-bounds",
        type=float,
        default=None,
        metavar="R",
        help="consistent: each body's mass within (1 +- R) times the URDF's",
    )
    p.add_argument(
        "--lmi-margin",
        type=float,
        default=1e-6,
        metavar="EPS",
        help="consistent: pseudo-inertia >= EPS * identity (default 1e-6)",
    )
    p.add_argument("--solver", default=None, choices=["CLARABEL", "SCS"], help="consistent: conic solver")
    p.add_argument("--seed", type=int, default=0, help="seed of the random states (base parameters, M(q) check)")
    p.add_argument("--out", type=Path, default=Path("identification"), help="output folder (default ./identification)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures and report.html")


def identify_command(args) -> int:
    """``adaptrack identify``: fit, print the summary, write the output folder."""
    from adaptrack.identify import Processing, identify
    from adaptrack.identify.export import open_folder

    processing = Processing(cutoff=args.cutoff, order=args.order, decimate=args.decimate, edge=args.edge)
    folder = open_folder(args.out)  # a folder that cannot be written fails before any work
    try:
        result = identify(
            args.logs,
            args.robot,
            validate=args.validate,
            columns=args.columns,
            processing=processing,
            friction=args.friction,
            coulomb_smoothing=args.coulomb_smoothing,
            payload_only=args.payload_only,
            bodies=args.bodies,
            estimator=args.estimator,
            prior=args.prior,
            prior_distance=args.prior_distance,
            prior_weight=args.prior_weight,
            mass_bounds=args.mass_bounds,
            lmi_margin=args.lmi_margin,
            solver=args.solver,
            seed=args.seed,
        )
        result.write(args.out, plots=not args.no_plots, folder=folder)
    finally:
        folder.abort()  # no-op once committed
    ls = result.ls
    print(
        f"{result.robot.name}: {result.base.rank} base parameters, condition number {ls.condition_number:.4g} "
        f"(scaled {ls.condition_number_scaled:.4g})"
    )
    for which, value in result.relative_error.items():
        count = result.pd_counts.get(which)
        pd = (
            f", M(q) positive definite at {count} of {result.pd_counts['samples']} configurations"
            if count is not None
            else ""
        )
        print(f"  {which}: relative error {100 * value:.4g} %{pd}")
    for fit in result.fits:
        if fit.role == "validation":
            print(
                f"  validation {fit.processed.log.path.name}: relative error "
                f"{100 * fit.stats('least_squares')['relative_error']:.4g} % (least squares)"
            )
    if result.problem.payload_frame is not None:
        from adaptrack.identify.export import body_summary

        s = body_summary(result.x[:10])
        print(
            f"  payload at {result.problem.payload_frame}: mass {s['mass']:.5g} kg, CoM "
            f"[{', '.join(f'{v:.4g}' for v in s['com'])}] m"
        )
    print(f"wrote {args.out}")
    return 0
