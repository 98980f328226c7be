"""A closed-loop run: the simulation front, its step check, accuracy estimate, jobs, and its result.

Imports engines, control, model and the floor; never viz, outputs, scenario, sweeps or cli.
"""
