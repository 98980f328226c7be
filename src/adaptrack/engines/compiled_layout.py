"""The compiled workspace's layout: header slots, field offsets and plan codes.

One float64 array (the *workspace*) holds everything the native loops (``_native.cpp``)
touch; its first slots hold its sizes, flags and offsets (the ``H_*`` and ``O_*`` indices
below). :mod:`adaptrack.engines.compiled` builds it, the kernels read it.
"""

from __future__ import annotations

import math

import numpy as np

INV_SQRT2 = 1.0 / math.sqrt(2.0)

# -- workspace header: slot indices (the values stored there are floats) -------------------------
(
    H_NV,
    H_P,
    H_F,
    H_NIN,
    H_PLAN,
    H_GAMMA_FULL,
    H_COUL_EPS,
    H_ARMATURE,
    H_PLANT_EPS,
    H_DT,
    H_PERIOD,
    H_SATURATION,
    H_BOUND,
) = range(13)
(
    O_X,
    O_XS,
    O_K,
    O_E,
    O_DE,
    O_DQ,
    O_S,
    O_DQR,
    O_DDQR,
    O_V1,
    O_V2,
    O_TAU,
    O_TAU0,
    O_EFF,
    O_LAM,
    O_KD,
    O_GAM,
    O_KNOWN,
    O_SEL,
    O_BPL,
    O_FCPL,
    O_TH,
    O_G,
    O_JS,
    O_BKN,
    O_AS,
    O_MQ,
    O_MDQ,
    O_TAPP,
    O_PEND,
    O_RATE,
    O_LIM,
) = range(13, 45)
HEADER = 45

PLAN_BODY, PLAN_COLUMNS, PLAN_BASIS, PLAN_KNOWN = 0, 1, 2, 3


class Layout:
    """Sizes and offsets of a workspace (also written into its header for the kernels).

    Args:
        nv: Joints.
        p: Adapted parameters.
        n_full: Columns of the full regressor (inertial + per-joint blocks).
        n_inertial: Inertial columns (10 per body).
        selection: Size of the parameterization's map (p column indices, or the f x p basis).
        gamma: Size of the gain (p for a diagonal one, p*p for a full one).
        n_internal: The law's internal states, after the estimates in the state (only the
            general loop of :mod:`adaptrack.engines.compiled_laws` runs laws that have them).
    """

    def __init__(self, nv: int, p: int, n_full: int, n_inertial: int, selection: int, gamma: int, n_internal: int = 0):
        n_state = 2 * nv + p + n_internal
        sizes = {
            O_X: n_state,
            O_XS: n_state,
            O_K: 4 * n_state,
            O_E: nv,
            O_DE: nv,
            O_DQ: nv,
            O_S: nv,
            O_DQR: nv,
            O_DDQR: nv,
            O_V1: nv,
            O_V2: nv,
            O_TAU: nv,
            O_TAU0: nv,
            O_EFF: nv,
            O_LAM: nv * nv,
            O_KD: nv * nv,
            O_GAM: gamma,
            O_KNOWN: n_full,
            O_SEL: selection,
            O_BPL: nv,
            O_FCPL: nv,
            O_TH: n_full,
            O_G: n_full,
            O_JS: 6,
            O_BKN: nv,
            O_AS: 60,
            O_MQ: nv,
            O_MDQ: nv,
            O_TAPP: nv,
            O_PEND: p,
            O_RATE: p,
            O_LIM: nv,
        }
        self.offsets: dict[int, int] = {}
        position = HEADER
        for slot in range(O_X, HEADER):
            self.offsets[slot] = position
            position += sizes[slot]
        self.sizes = sizes
        self.size = position
        self.nv, self.p, self.n_state = nv, p, n_state

    def view(self, ws: np.ndarray, slot: int, shape=None) -> np.ndarray:
        """A view of one field of ``ws``."""
        start = self.offsets[slot]
        out = ws[start : start + self.sizes[slot]]
        return out if shape is None else out.reshape(shape)


# -- the law workspace of the general continuous loop (:mod:`adaptrack.engines.compiled_laws`) -------------
# A second float64 array beside the workspace above: the law's and the modifications' constants
# and the scratch of the modified laws (header slots ``L_*``, field offsets ``Q_*``).
(
    L_LAW,
    L_GAMMA_FULL,
    L_SIGMA,
    L_DEADZONE,
    L_BOUNDS,
    L_SAT_AWARE,
    L_NB,
    L_NVISC,
    L_VGAMMA,
    L_VLOG,
    L_NI,
    L_LF,
    L_FORGET,
    L_KBOUND,
    L_CSEL,
) = range(15)
(
    Q_YP,
    Q_TK,
    Q_SL,
    Q_G,
    Q_T1,
    Q_T2,
    Q_GAMMA,
    Q_CENTER,
    Q_LOWER,
    Q_UPPER,
    Q_SATLIM,
    Q_TCMD0,
    Q_TAPP0,
    Q_BIDX,
    Q_BGAM,
    Q_VIDX,
    Q_EB,
    Q_PINV,
    Q_M,
    Q_YF,
    Q_BAUG,
    Q_YPM,
    Q_YBM,
    Q_YPA,
    Q_YBA,
    Q_W,
    Q_EPS,
    Q_R,
    Q_PSYM,
    Q_PW,
    Q_CSEL,
    Q_TLAW,
    Q_PEND,
    Q_RATE,
    Q_SUP,
    Q_GRAV,
) = range(15, 51)
LAW_HEADER = 51

LAW_GRADIENT, LAW_PHYSICAL, LAW_COMPOSITE = 0, 1, 2


class LawLayout:
    """Sizes and offsets of a law workspace (also written into its header for the kernels).

    Args:
        nv: Joints.
        p: Adapted parameters.
        n_full: Columns of the full regressor.
        n_bodies: Adapted bodies of the physically consistent law (0 for the gradient law).
        n_viscous: Its adapted parameters outside the bodies (viscous, Coulomb, armature).
        n_inertial: Inertial columns of the momentum regressors of the composite law (10 per
            body; 0 for the other laws).
        n_internal: The law's internal states (the sampled loop's pending states and rate
            hold the estimates and those).
    """

    def __init__(
        self, nv: int, p: int, n_full: int, n_bodies: int, n_viscous: int, n_inertial: int = 0, n_internal: int = 0
    ):
        composite = n_inertial > 0
        aug = nv * (p + 1) if composite else 0  # the composite law's augmented regressors (known part as one column)
        sizes = {
            Q_YP: nv * p,
            Q_TK: nv,
            Q_SL: nv,
            Q_G: p,
            Q_T1: p,
            Q_T2: p,
            Q_GAMMA: p * p,
            Q_CENTER: p,
            Q_LOWER: p,
            Q_UPPER: p,
            Q_SATLIM: nv,
            Q_TCMD0: nv,
            Q_TAPP0: nv,
            Q_BIDX: 10 * n_bodies,
            Q_BGAM: n_bodies,
            Q_VIDX: n_viscous,
            Q_EB: 160,
            Q_PINV: 160,
            Q_M: 48,
            Q_YF: nv * n_full,
            Q_BAUG: n_full * (p + 1) if composite else 0,
            Q_YPM: nv * n_inertial,
            Q_YBM: nv * n_inertial,
            Q_YPA: aug,
            Q_YBA: aug,
            Q_W: aug,
            Q_EPS: nv,
            Q_R: nv,
            Q_PSYM: p * p if composite else 0,
            Q_PW: p * nv if composite else 0,
            Q_CSEL: p if composite else 0,
            Q_TLAW: nv,
            Q_PEND: p + n_internal,
            Q_RATE: p + n_internal,
            Q_SUP: nv * n_inertial // 10,
            Q_GRAV: 3,
        }
        self.offsets: dict[int, int] = {}
        position = LAW_HEADER
        for slot in range(Q_YP, LAW_HEADER):
            self.offsets[slot] = position
            position += sizes[slot]
        self.sizes = sizes
        self.size = position

    def view(self, lw: np.ndarray, slot: int, shape=None) -> np.ndarray:
        """A view of one field of ``lw``."""
        start = self.offsets[slot]
        out = lw[start : start + self.sizes[slot]]
        return out if shape is None else out.reshape(shape)
