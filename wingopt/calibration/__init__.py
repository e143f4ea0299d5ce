"""Calibration and support (SPEC §7; paper §3.8–3.9, App. D).

``support``     the nearest-neighbour support score d20 (paper Eq. D6) and its bins
``conformal``   normalised scores with floors, the finite-sample quantile and the four
                interval methods behind one ``conformalize`` / ``predict_interval`` object
``shift``       the shift-aware methods (beyond the paper): weighted split
                conformal with a classifier density ratio, and the support-normalised score
``evaluation``  point accuracy, coverage and normalised width of any partition
"""
