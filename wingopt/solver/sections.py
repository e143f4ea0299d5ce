"""Section polars of the wing's NACA 2412 from NeuralFoil (beyond the paper; the start of
the total-drag extension, docs/solver.md, "Section polars").

The vortex lattice gives the induced drag only (paper § Limitations, first point).
Profile drag comes from the section: NeuralFoil (Sharpe and Hansman; a physics-informed
network trained on XFOIL, vectorised numpy) gives ``CL, CD, CM`` at ``(alpha, Re)`` and an
``analysis_confidence`` in [0, 1]. Its ``xlarge`` model agrees with Debian's XFOIL 6.99 on
the NACA 2412 to a median 1.0% and at most 4.7% in CD over Re 0.5, 1, 2, 3 million and
alpha -4 to 11 deg (``tests/test_section_polars.py``). NeuralFoil is a dependency of
AeroSandbox (the project's dev extra); it is imported when first used.
"""

from __future__ import annotations

import numpy as np

#: The wing's section (``docs/solver.md``: the camber line of the lattice is the NACA 2412's).
SECTION = "naca2412"
#: NeuralFoil's model sizes, smallest first.
MODEL_SIZES: tuple[str, ...] = ("xxsmall", "xsmall", "small", "medium", "large", "xlarge", "xxlarge", "xxxlarge")


def section_polar(alpha, Re, model_size: str = "xlarge", n_crit: float = 9.0) -> dict[str, np.ndarray]:
    """``CL, CD, CM`` and ``confidence`` of the NACA 2412 at ``alpha`` [deg] and ``Re`` [-]
    (broadcast together; free transition at ``n_crit``). ``ValueError`` for an unknown
    model size or a non-positive or non-finite Reynolds number."""
    if model_size not in MODEL_SIZES:
        raise ValueError(f"unknown NeuralFoil model size {model_size!r} (sizes: {', '.join(MODEL_SIZES)})")
    alpha, Re = np.broadcast_arrays(np.asarray(alpha, float), np.asarray(Re, float))
    if not (np.isfinite(Re).all() and (Re > 0).all() and np.isfinite(alpha).all()):
        raise ValueError("section polars need finite angles and positive, finite Reynolds numbers")
    import aerosandbox as asb
    import neuralfoil as nf

    out = nf.get_aero_from_airfoil(asb.Airfoil(SECTION), alpha=alpha.ravel(), Re=Re.ravel(), n_crit=n_crit,
                                   model_size=model_size)
    return {"CL": np.asarray(out["CL"]).reshape(alpha.shape), "CD": np.asarray(out["CD"]).reshape(alpha.shape),
            "CM": np.asarray(out["CM"]).reshape(alpha.shape),
            "confidence": np.asarray(out["analysis_confidence"]).reshape(alpha.shape)}
