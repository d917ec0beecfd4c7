"""Small ARX control paths shared by the loop-analysis and line-predictor tests (plain data, no oracle)."""

import numpy as np

import mslms.control as mc


def siso_model() -> mc.ARXModel:
    """e_k = 1.5 e_{k-1} - 0.8 e_{k-2} + 0.6 u_{k-1} + 0.3 u_{k-2}: one-sample delay, poles at |z| = 0.89."""
    return mc.ARXModel(a=np.array([[[-1.5]], [[0.8]]]), b=np.array([[[0.0]], [[0.6]], [[0.3]]]))


def mimo_model(seed: int = 3) -> mc.ARXModel:
    """A coupled 2x2 ARX path with a one-sample delay."""
    rng = np.random.default_rng(seed)
    a = np.zeros((2, 2, 2))
    a[0] = -1.2 * np.eye(2) + 0.05 * rng.standard_normal((2, 2))
    a[1] = 0.5 * np.eye(2)
    b = np.zeros((3, 2, 2))
    b[1] = np.eye(2) + 0.2 * rng.standard_normal((2, 2))
    b[2] = 0.3 * rng.standard_normal((2, 2))
    return mc.ARXModel(a=a, b=b)
