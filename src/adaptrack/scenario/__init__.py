"""Scenario files: the strict schema, bounded YAML reading, assembly into simulations, the runner.

Imports outputs, viz, sim, engines, control, model and the floor; sweeps and cli import it.
"""
