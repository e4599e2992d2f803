"""Hertz normal contact law (paper §2.2, Eqs. 5-6; spec §4).

For two spheres of radius R pressed together by an overlap h (m), the normal
compressive force is

    f(h) = (4/3) sqrt(R/2) E h^{3/2}          (N)

its stored elastic energy is

    W(h) = (2/5) c h^{5/2},  c = (4/3) sqrt(R/2) E     (J, dW/dh = f)

and its tangent stiffness is

    K(h) = df/dh = 2 E sqrt(h R / 2)          (N/m).

E is the constrained modulus exactly as given (Pa, no Poisson factor). There is
no tension: f = K = 0 for h <= 0 (an open contact), and the inverse returns
h = 0 for f <= 0.

All functions are vectorised over numpy arrays and return float arrays (or
numpy floats for scalar input).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "hertz_coefficient",
    "hertz_force",
    "hertz_stiffness",
    "hertz_overlap",
    "hertz_energy",
]


def hertz_coefficient(R: float, E: float) -> float:
    """The constant c in f = c h^{3/2}: c = (4/3) sqrt(R/2) E, in N/m^{3/2}.

    R: particle radius (m). E: constrained modulus (Pa).
    """
    return (4.0 / 3.0) * np.sqrt(R / 2.0) * E


def hertz_force(contact_overlap, R: float, E: float):
    """Compressive contact force f = (4/3) sqrt(R/2) E h^{3/2} (N); 0 for h <= 0.

    contact_overlap: overlap h (m), any shape. R: radius (m). E: modulus (Pa).
    """
    h = np.maximum(np.asarray(contact_overlap, dtype=float), 0.0)
    return hertz_coefficient(R, E) * h * np.sqrt(h)


def hertz_stiffness(contact_overlap, R: float, E: float):
    """Tangent contact stiffness K = 2 E sqrt(h R / 2) = df/dh (N/m); 0 for h <= 0.

    contact_overlap: overlap h (m), any shape. R: radius (m). E: modulus (Pa).
    """
    h = np.maximum(np.asarray(contact_overlap, dtype=float), 0.0)
    return 2.0 * E * np.sqrt(h * (R / 2.0))


def hertz_overlap(contact_force, R: float, E: float):
    """Inverse of :func:`hertz_force`: overlap h = (f / c)^{2/3} (m); 0 for f <= 0.

    contact_force: compressive force f (N), any shape. R: radius (m). E: modulus (Pa).
    """
    f = np.maximum(np.asarray(contact_force, dtype=float), 0.0)
    q = np.cbrt(f / hertz_coefficient(R, E))
    return q * q


def hertz_energy(contact_overlap, R: float, E: float):
    """Elastic energy W = (2/5) c h^{5/2} stored in a contact (J); 0 for h <= 0. dW/dh = f.

    contact_overlap: overlap h (m), any shape. R: radius (m). E: modulus (Pa).
    """
    h = np.maximum(np.asarray(contact_overlap, dtype=float), 0.0)
    return 0.4 * hertz_coefficient(R, E) * h * h * np.sqrt(h)
