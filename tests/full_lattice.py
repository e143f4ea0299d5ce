"""Independent full-aircraft VLM (no symmetry, numpy reference kernels) for tests.

Every panel of both halves is built explicitly and one dense system is solved, so
that the half-system machinery of the solver can be checked against it.
"""

from __future__ import annotations

import numpy as np

from wingopt.conventions import G2B, MIRROR
from wingopt.solver import forces as fz
from wingopt.solver.fuselage import munk_moment
from wingopt.solver.kernels import horseshoe_velocity, segment_velocity
from wingopt.solver.mesh import WING, build_lattice
from wingopt.solver.onset import onset_velocity


def full_panels(lattice, b: int, whole_aircraft: bool):
    lat = lattice
    keep_R = np.arange(lat.n_mirrored) if whole_aircraft else np.flatnonzero(lat.surface == WING)
    keep_V = np.arange(lat.n_mirrored, lat.n_panels) if whole_aircraft else np.array([], int)
    A, E = lat.nodes[b, lat.ia], lat.nodes[b, lat.ib]
    R, V = keep_R, keep_V
    def cat(right, left, fin):
        return np.concatenate([right, left, fin])

    return dict(
        cp=cat(lat.cp[b, R], lat.cp[b, R] * MIRROR, lat.cp[b, V]),
        n=cat(lat.normal[b, R], lat.normal[b, R] * MIRROR, lat.normal[b, V]),
        a=cat(A[R], E[R] * MIRROR, A[V]),
        e=cat(E[R], A[R] * MIRROR, E[V]),
        surf=cat(lat.surface[R], lat.surface[R], lat.surface[V]),
        core2=lat.core2[b],
    )


def full_coefficients(wing, state, config, whole_aircraft=False):
    """Coefficients [B] of one state from one dense solve of all panels, case by case."""
    lattice = build_lattice(wing, config.lattice, config.aircraft if whole_aircraft else None)
    rows = []
    for b in range(len(wing)):
        P = full_panels(lattice, b, whole_aircraft)
        core = P["core2"][P["surf"][:, None], P["surf"][None, :]]
        aic = np.sum(horseshoe_velocity(P["cp"][:, None], P["a"][None], P["e"][None], core) * P["n"][:, None], -1)
        mid, bound = 0.5 * (P["a"] + P["e"]), P["e"] - P["a"]
        W = horseshoe_velocity(mid[:, None], P["a"][None], P["e"][None], core)
        d = np.arange(len(mid))
        W[d, d] -= segment_velocity(mid[:, None], P["a"][None], P["e"][None], core)[d, d]
        one = wing.take([b])
        from dataclasses import replace

        st = replace(state, **{k: np.atleast_1d(np.broadcast_to(getattr(state, k), wing.V.shape))[b:b + 1]
                               for k in ("alpha", "V", "beta", "p_hat", "q_hat", "r_hat")})
        U_cp = onset_velocity(P["cp"][None], one, st)[0]
        gamma = np.linalg.solve(aic, -np.sum(U_cp * P["n"], -1))
        vel = onset_velocity(mid[None], one, st)[0] + np.einsum("ijc,j->ic", W, gamma)
        F = config.rho * gamma[:, None] * np.cross(vel, bound)
        Ft, Mt = F.sum(0), np.cross(mid, F).sum(0)
        q = 0.5 * config.rho * one.V**2
        if whole_aircraft:
            fus = config.aircraft
            Mt = Mt + (munk_moment(st.alpha, np.atleast_1d(st.beta), q, fus.fuselage_length,
                                   fus.fuselage_diameter) @ G2B)[0]
        co = fz.body_coefficients(Ft[None, None], Mt[None, None], q, one.s_ref, one.c_ref, one.b_ref)
        lift, drag = fz.wind_lift_drag(Ft[None, None], st.alpha)
        co["CL"], co["CD"] = lift / (q * one.s_ref), drag / (q * one.s_ref)
        rows.append({k: float(np.ravel(v)[0]) for k, v in co.items()})
    return {k: np.array([r[k] for r in rows]) for k in rows[0]}
