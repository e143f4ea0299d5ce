"""Wing, reference aircraft and lattice settings as validated frozen dataclasses."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from wingopt.conventions import reference_geometry


class GeometryError(ValueError):
    """A wing or setting that the solver cannot represent (names the field and case)."""


#: The wings and speeds the solver can represent, whatever the design box (docs/solver.md,
#: "Representable cases"): lengths [m], taper [-] and speed [m/s] within these ranges keep
#: every intermediate far inside float64 and the lattice non-degenerate. Generous by
#: orders of magnitude against paper Table 1; ``wingopt solve --allow-outside-bounds``
#: may go anywhere inside them.
LIMITS: dict[str, tuple[float, float]] = {"c_r": (1e-2, 1e2), "b": (1e-2, 1e3), "taper": (1e-2, 10.0),
                                          "V": (1e-3, 1e3)}
#: Aspect ratio ``(2b)^2 / S`` [-] of a representable wing.
ASPECT_RATIO_LIMITS = (0.1, 1000.0)
#: Largest warp ``|twist| c_r / b`` [-]: how far the root's trailing edge is lifted per unit
#: span by the twist; beyond ~1 the twisted strips fold onto each other and the panels degenerate.
MAX_WARP = 1.0
#: Angles [deg] stay below this magnitude (the small-angle lattice of docs/solver.md).
MAX_ABS_DEG = 60.0


def limit_rules(column: str, v: np.ndarray) -> list[tuple[np.ndarray, str]]:
    """``(bad[B], why)`` of the rules of one column of :data:`LIMITS` (none for another column)."""
    if column not in LIMITS:
        return []
    lo, hi = LIMITS[column]
    return [(v <= 0, "must be positive"),
            ((v < lo) | (v > hi), f"outside what the solver can represent [{lo:g}, {hi:g}]")]


def shape_rules(c_r: np.ndarray, b: np.ndarray, taper: np.ndarray,
                twist: np.ndarray) -> list[tuple[str, np.ndarray, str]]:
    """``(column, bad[B], why)`` of the rules on the wing's shape (aspect ratio, warp;
    ``twist`` in radians), for lengths that pass :func:`limit_rules`."""
    aspect = 4.0 * b / (c_r * (1.0 + taper))
    lo, hi = ASPECT_RATIO_LIMITS
    return [("b", (aspect < lo) | (aspect > hi),
             f"aspect ratio 4b/(c_r (1 + taper)) outside what the solver can represent [{lo:g}, {hi:g}]"),
            ("twist", np.abs(twist) * c_r / b > MAX_WARP,
             f"warp |twist| c_r / b above {MAX_WARP:g} (the twisted panels degenerate)")]


def _as_batch(name: str, value, n: int | None = None) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.ndim != 1:
        raise GeometryError(f"{name}: expected a scalar or 1-D array, got shape {arr.shape}")
    if n is not None and arr.size == 1 and n > 1:
        arr = np.full(n, arr[0])
    bad = ~np.isfinite(arr)
    if bad.any():
        raise GeometryError(f"{name}: non-finite value in case {int(np.argmax(bad))}")
    return arr


@dataclass(frozen=True)
class WingBatch:
    """A batch of trapezoidal wings and their operating points (one case per entry).

    Attributes
    ----------
    c_r[B] : root chord [m]
    b[B] : semi-span measured along the dihedral line [m]; full span ``B = 2b``
    taper[B] : tip chord / root chord [-]
    sweep[B] : quarter-chord sweep [rad], positive aft
    twist[B] : washout [rad]; the tip incidence is ``twist`` *below* the root, linear in span
    dihedral[B] : dihedral [rad], positive tip up
    alpha[B] : angle of attack [rad]
    V[B] : freestream speed [m/s]
    camber : bool — NACA 2412 mean-line camber in the normals (False: flat plate)
    """

    c_r: np.ndarray
    b: np.ndarray
    taper: np.ndarray
    sweep: np.ndarray
    twist: np.ndarray
    dihedral: np.ndarray
    alpha: np.ndarray
    V: np.ndarray
    camber: bool = True

    def __post_init__(self):
        n = max(np.size(getattr(self, k)) for k in self._fields())
        for k in self._fields():
            object.__setattr__(self, k, _as_batch(k, getattr(self, k), n))
            if getattr(self, k).size != n:
                raise GeometryError(f"{k}: {getattr(self, k).size} values for a batch of {n}")
        for k in ("sweep", "dihedral", "alpha", "twist"):
            bad = np.abs(getattr(self, k)) >= np.deg2rad(MAX_ABS_DEG)
            if bad.any():
                raise GeometryError(f"{k}: |angle| must be below {MAX_ABS_DEG:g} deg, case {int(np.argmax(bad))}")
        rules = [(k, bad, why) for k in LIMITS for bad, why in limit_rules(k, getattr(self, k))]
        for k, bad, why in rules + shape_rules(self.c_r, self.b, self.taper, self.twist):
            if bad.any():
                i = int(np.argmax(bad))
                raise GeometryError(f"{k}: {why}, case {i} has {getattr(self, k)[i]:g}")

    @staticmethod
    def _fields() -> tuple[str, ...]:
        return ("c_r", "b", "taper", "sweep", "twist", "dihedral", "alpha", "V")

    @classmethod
    def from_degrees(cls, *, c_r, b, taper, sweep, twist, dihedral, alpha, V, camber=True) -> "WingBatch":
        """Build from table units (angles in degrees)."""
        d = np.deg2rad
        return cls(c_r=c_r, b=b, taper=taper, sweep=d(np.asarray(sweep, float)), twist=d(np.asarray(twist, float)),
                   dihedral=d(np.asarray(dihedral, float)), alpha=d(np.asarray(alpha, float)), V=V, camber=camber)

    def __len__(self) -> int:
        return self.c_r.size

    def take(self, idx) -> "WingBatch":
        """Sub-batch of the cases ``idx``."""
        kw = {k: getattr(self, k)[idx] for k in self._fields()}
        return WingBatch(**kw, camber=self.camber)

    @property
    def s_ref(self) -> np.ndarray:
        """Reference area ``S = b c_r (1+taper)`` [m^2]."""
        return reference_geometry(self.c_r, self.b, self.taper)[0]

    @property
    def c_ref(self) -> np.ndarray:
        """Mean aerodynamic chord [m]."""
        return reference_geometry(self.c_r, self.b, self.taper)[2]

    @property
    def b_ref(self) -> np.ndarray:
        """Full span ``B = 2b`` [m] (the rolling/yawing-moment reference length)."""
        return 2.0 * self.b


@dataclass(frozen=True)
class TailSurface:
    """A fixed flat-plate tail surface (paper Table A2). Lengths [m], x from the nose."""

    root_chord: float
    tip_chord: float
    span: float
    x_le: float
    z: float
    dihedral_deg: float  # 0 for a horizontal tail, 90 for a vertical fin
    sweep_qc_deg: float = 0.0
    n_chord: int = 8
    n_span: int = 8

    def __post_init__(self):
        for k in ("root_chord", "tip_chord", "span"):
            if not getattr(self, k) > 0:
                raise GeometryError(f"tail {k} must be positive")
        if self.n_chord < 1 or self.n_span < 1:
            raise GeometryError("tail lattice counts must be at least 1")


@dataclass(frozen=True)
class ReferenceAircraft:
    """The fixed fuselage and tails around the varying wing (paper Table A2).

    Assumptions the table leaves open (docs/solver.md): positions are the root
    leading edges, measured aft from the nose; all three surfaces share one vertical
    position (z = 1.90 m), so the tail plane is the wing root plane; the horizontal-tail
    span is its semi-span (the same convention as the wing's ``b``); the fin span is
    its height above the root plane; both tails are flat plates with an unswept
    quarter-chord line and no incidence; the fuselage is a prolate spheroid of the
    given length and diameter that contributes only its Munk moments.
    """

    wing_x_le: float = 1.75
    wing_z: float = 1.90
    htail: TailSurface = field(default_factory=lambda: TailSurface(1.95, 0.60, 1.00, 4.05, 1.90, 0.0))
    vtail: TailSurface = field(default_factory=lambda: TailSurface(1.95, 1.00, 1.30, 4.05, 1.90, 90.0))
    fuselage_length: float = 6.0
    fuselage_diameter: float = 0.5

    def __post_init__(self):
        # the symmetric/antisymmetric split needs a mirrored horizontal tail and a fin
        # lying in the plane of symmetry
        if not -60.0 < self.htail.dihedral_deg < 60.0:
            raise GeometryError("the horizontal tail's dihedral must lie within (-60, 60) deg")
        if self.vtail.dihedral_deg != 90.0:
            raise GeometryError("the vertical tail must stand in the plane of symmetry (dihedral_deg = 90)")
        if not 0 < self.fuselage_diameter < self.fuselage_length:
            raise GeometryError("the fuselage diameter must be positive and below its length")


@dataclass(frozen=True)
class LatticeSettings:
    """Wing lattice and kernel settings (paper Table 2: 20 x 40 per semi-span)."""

    n_chord: int = 20
    n_span: int = 40
    #: Vortex-core radius of wing wake legs seen by tail control points, as a
    #: fraction of the wing's spanwise panel width: the tail sits in the wing's
    #: wake sheet, and the core spreads each discrete leg over its strip.
    wake_core_fraction: float = 0.5

    def __post_init__(self):
        if self.n_chord < 1 or self.n_span < 1:
            raise GeometryError("lattice counts must be at least 1")
        if not 0 <= self.wake_core_fraction <= 2:
            raise GeometryError("wake_core_fraction must lie in [0, 2]")
