"""Debian's XFOIL 6.99 as the reference of the section polars (issue: total drag).

One angle of attack per process: XFOIL 6.99 stops with SIGFPE when it leaves OPER after
a converged point, so each run sets the section, the Reynolds number and one angle, and
its printed ``CL`` and ``CD`` (the last iterate) are read from its output; a point whose
viscous iteration did not converge is returned as NaN."""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile

import numpy as np

_CL = re.compile(r"a =\s*(-?[\d.]+)\s+CL =\s*(-?[\d.]+)")
_CD = re.compile(r"CD =\s*(-?[\d.]+)")


def xfoil_path() -> str | None:
    return shutil.which("xfoil")


def xfoil_point(naca: str, alpha: float, Re: float, n_crit: float = 9.0, iterations: int = 300,
                timeout: float = 60.0) -> tuple[float, float]:
    """``(CL, CD)`` of the NACA section at ``alpha`` [deg] and ``Re`` (free transition at
    ``n_crit``); NaN where XFOIL did not converge."""
    script = (f"PLOP\nG F\n\nNACA {naca}\nOPER\nVISC {Re:.0f}\nVPAR\nN {n_crit:g}\n\nITER {iterations}\n"
              f"ALFA {alpha:g}\n\nQUIT\n")
    with tempfile.TemporaryDirectory() as cwd:
        run = subprocess.run([xfoil_path()], input=script, capture_output=True, text=True, timeout=timeout, cwd=cwd)
    out = run.stdout
    cl, cd = _CL.findall(out), _CD.findall(out)
    if not cl or not cd or "VISCAL:  Convergence failed" in out:
        return float("nan"), float("nan")
    return float(cl[-1][1]), float(cd[-1])


def xfoil_polar(naca: str, alphas, Re: float, n_crit: float = 9.0) -> tuple[np.ndarray, np.ndarray]:
    pts = [xfoil_point(naca, float(a), Re, n_crit) for a in alphas]
    return np.array([p[0] for p in pts]), np.array([p[1] for p in pts])
