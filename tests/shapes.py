"""Test shapes shared by several test modules."""

import numpy as np


def face_curves(k=6, n=30, width=1.0, nose=12.0, top=60.0, falloff=400.0):
    """Level curves of a face-like bump: ellipses on z = nose exp(-r^2 / falloff) - 0.01 r^2.

    Returns
    -------
    points : (k, n, 3) float, mm
    levels : (k,) float, mm, from 6 to `top`
    """
    lam = np.linspace(6.0, top, k)
    s = np.linspace(0, 2 * np.pi, n, endpoint=False)
    x = width * 0.8 * lam[:, None] * np.sin(s)
    y = lam[:, None] * np.cos(s)
    r2 = x ** 2 + y ** 2
    z = nose * np.exp(-r2 / falloff) - 0.01 * r2 - nose
    return np.stack([x, y, z], -1), lam
