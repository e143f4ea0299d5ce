"""Independent cross-check solver for the tests and benchmarks: the same wing in AeroSandbox's VLM.

AeroSandbox (``pip install wingopt[dev]``) is an independent open-source VLM: its own
mesher, kernels and finite-difference stability derivatives. The wing is given one
cross-section per wingopt lattice station, so that both solvers see a twist that is
exactly linear in span (a single two-section AeroSandbox wing would loft leading and
trailing edges linearly, as Tornado does). AeroSandbox puts the NACA 2412 camber into
the geometry; wingopt tilts the normals.
"""

from __future__ import annotations

import numpy as np

from wingopt.solver.mesh import trapezoid_corners


def _asb():
    try:
        import aerosandbox as asb
    except ImportError as exc:  # pragma: no cover - dev extra missing
        raise ImportError("the AeroSandbox cross-check needs the dev extra: pip install -e '.[dev]'") from exc
    return asb


def asb_vlm(wing, i: int = 0, n_chord: int = 20, n_span: int = 40, camber: bool = True):
    """An AeroSandbox ``VortexLatticeMethod`` for case ``i`` of a :class:`WingBatch`.

    Geometry frame as wingopt's (x aft, y right, z up), origin and moment reference at
    the root quarter chord; reference area, chord and span are wingopt's S, mac, 2b.
    """
    asb = _asb()
    w = wing.take([i])
    le = trapezoid_corners(np.zeros((1, 3)), w.b, w.c_r, w.c_r * w.taper, w.sweep, w.dihedral, w.twist,
                           1, n_span)[0, 0]  # leading edge of each station [S+1, 3]
    eta = np.linspace(0.0, 1.0, n_span + 1)
    chord = w.c_r[0] * (1 - (1 - w.taper[0]) * eta)
    incidence_deg = -np.rad2deg(w.twist[0]) * eta
    airfoil = asb.Airfoil("naca2412" if camber else "naca0012")
    xsecs = [asb.WingXSec(xyz_le=le[k], chord=chord[k], twist=incidence_deg[k], airfoil=airfoil)
             for k in range(n_span + 1)]
    plane = asb.Airplane(wings=[asb.Wing(xsecs=xsecs, symmetric=True)], xyz_ref=[0.0, 0.0, 0.0],
                         s_ref=float(w.s_ref[0]), c_ref=float(w.c_ref[0]), b_ref=float(w.b_ref[0]))
    atmo = asb.Atmosphere(altitude=1200.0)
    op = asb.OperatingPoint(atmosphere=atmo, velocity=float(w.V[0]), alpha=float(np.rad2deg(w.alpha[0])))
    return asb.VortexLatticeMethod(airplane=plane, op_point=op, xyz_ref=[0.0, 0.0, 0.0],
                                   spanwise_resolution=1, chordwise_resolution=n_chord,
                                   chordwise_spacing_function=np.linspace, spanwise_spacing_function=np.linspace)

