"""The arm's model: URDF loading, payloads, inertial parameters, the regressor, identifiability.

Pinocchio and NumPy: imports only the floor (``errors``, ``io``, ``bundled``); every other layer builds on it.
"""
