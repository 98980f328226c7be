"""The figures of a run, one module each, registered in :mod:`adaptrack.outputs.figures.registry`.

Each module builds one :class:`~adaptrack.outputs.figure_spec.FigureSpec` from a
:class:`~adaptrack.outputs.figures.registry.FigureContext`; imports the figure specs of
:mod:`adaptrack.outputs.figure_spec`, model, engines (the native bridge) and NumPy.
"""
