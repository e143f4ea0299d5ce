"""Settings of the support score and the conformal calibration (a preset's ``[calibrate]``)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from wingopt.settingsbase import Strict


class CalibrateSettings(Strict):
    """Support score and conformal calibration (SPEC §7, paper App. D); paper values."""

    levels: list[float] = Field([0.90, 0.95], min_length=1, description="nominal coverages calibrated")
    certificate_level: float = Field(0.95, description="the level of the optimisation certificate")
    neighbours: int = Field(20, ge=1, le=1000, description="k of the support score d_k")
    floor_quantile: float = Field(0.10, ge=0, le=1, description="Q of the calibration sigma in the floor")
    floor_fraction: float = Field(0.01, gt=0, le=1, description="share of the training sd in the floor")
    support_percentiles: list[float] = Field([50.0, 80.0, 95.0], min_length=1)
    # beyond the paper (wingopt.calibration.shift; docs/calibration.md): the
    # shift-aware interval methods also fitted; [] is the paper's calibration
    shift_methods: list[Literal["support_normalised", "weighted_joint"]] = Field(
        [], description="shift-aware methods fitted besides the paper's four")
    ratio_penalty: float = Field(1.0, gt=0, le=1e6, description="L2 penalty of weighted_joint's density-ratio classifier")

    @model_validator(mode="after")
    def _consistent(self):
        if len(set(self.shift_methods)) != len(self.shift_methods):
            raise ValueError(f"calibrate.shift_methods holds a method twice: {self.shift_methods}")
        if any(not 0 < v < 1 for v in self.levels) or len({round(100 * v, 6) for v in self.levels}) != len(self.levels):
            raise ValueError(f"calibrate.levels must be distinct values in (0, 1), got {self.levels}")
        if self.certificate_level not in self.levels:
            raise ValueError(f"calibrate.certificate_level {self.certificate_level} is not one of calibrate.levels "
                             f"{self.levels}")
        p = self.support_percentiles
        if any(b <= a for a, b in zip(p, p[1:])) or p[0] <= 0 or p[-1] >= 100:
            raise ValueError(f"calibrate.support_percentiles must increase strictly within (0, 100), got {p}")
        return self
