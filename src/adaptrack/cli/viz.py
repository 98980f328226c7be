"""Glue between ``adaptrack run --viz/--html`` and :mod:`adaptrack.viz`."""

from __future__ import annotations

__all__ = ["visualize"]


def visualize(outcome, args) -> None:
    """Show the run of the controller under test in meshcat and/or write the offline HTML."""
    from adaptrack import viz

    main = outcome.main
    robot = outcome.prepared.robot
    schedule = [(p.payload, p.t_on, p.t_off) for p in outcome.prepared.payloads]
    if args.html is not None:
        viz.export_html(args.html, robot, main.time, main.q, main.q_d, schedule)
        print(f"wrote {args.html}")
    if args.viz:
        viz.show_run(
            robot,
            main.time,
            main.q,
            main.q_d,
            schedule,
            host=args.viz_host,
            open_browser=not args.no_browser,
            speed=args.speed,
            timeout=args.viz_timeout,
        )
