"""Surrogates of the 16 targets (SPEC §6; paper §3.6–3.7, App. B).

``nets``       the physics-structured dual-head ensemble and the compact MLP (torch)
``scaling``    standardisation on training statistics (paper Eq. B1)
``fit``        their joint training under paper Eq. B5–B7
``baselines``  ridge and the 16 LightGBM regressors
``selection``  NRMSE, boundary sign accuracy, rank quality, the composite score (Eq. 12)
``bundle``     all fitted models as one table, and predictions from it
"""
