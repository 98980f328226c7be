"""A run's outputs: CSV and summary tables, figures, the report page, the transactional run folder.

Imports viz, sim, engines, control, model and the floor; scenario, sweeps and cli import it.
"""
