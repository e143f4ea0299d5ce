"""Settings of the robust three-speed search (``[search]``) and of the frozen designs (``[freeze]``)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from wingopt.settingsbase import Strict


class SearchSettings(Strict):
    """Robust three-speed search (SPEC §8, paper App. E); defaults are the paper's values."""

    log2_geometries: int = Field(14, ge=4, le=20, description="2**k scrambled-Sobol geometries")
    weight: float = Field(5886.0, gt=0, description="W [N]")
    speeds: list[float] = Field([38.0, 45.0, 52.0], min_length=1, max_length=8)
    speed_weights: list[float] = Field([0.25, 0.50, 0.25], min_length=1, max_length=8)
    alpha_range: list[float] = Field([-2.5, 7.5], min_length=2, max_length=2, description="trim range [deg]")
    bisection_steps: int = Field(15, ge=1, le=60)
    # the certificate's interval method; support_normalised and weighted_joint (# beyond the paper) need calibrate.shift_methods to hold them
    method: Literal["global_joint", "support_mondrian", "support_normalised", "weighted_joint"] = "global_joint"
    level: float = Field(0.95, gt=0, lt=1, description="level of the certificate bounds")
    lift_tolerance: float = Field(0.05, gt=0, lt=1, description="tau_L of paper Eq. E2")
    load_percentile: float = Field(95.0, gt=0, lt=100, description="training percentile of |C_shear|, |C_twist|")
    support_percentile: float = Field(95.0, gt=0, lt=100, description="calibration percentile of d20")
    sensitivity_lift_tolerances: list[float] = Field([0.03, 0.05, 0.07], max_length=16)
    sensitivity_load_percentiles: list[float] = Field([90.0, 95.0, 99.0], max_length=16)
    # the directional deficit's required margins (docs/search.md, "Directional objective"):
    # "training_share" sets tau_beta s_Nbeta to the N_beta that directional_share_beta of the
    # training rows reach and -tau_r s_Nr to the N_r that directional_share_r of them stay
    # below (the paper's satisfied shares, 24.63% and 73.66%, at which its tau is 0);
    # "fixed" uses directional_tau_beta and directional_tau_r (0, 0: the paper's Eq. E9)
    directional_margin: Literal["training_share", "fixed"] = "training_share"
    directional_share_beta: float = Field(0.2463, gt=0, lt=1, description="training share with N_beta >= margin")
    directional_share_r: float = Field(0.7366, gt=0, lt=1, description="training share with N_r <= -margin")
    directional_tau_beta: float = Field(0.0, description="tau_beta [-] when directional_margin = fixed")
    directional_tau_r: float = Field(0.0, description="tau_r [-] when directional_margin = fixed")
    # beyond the paper (wingopt.search.optimise): "sobol" is the paper's search
    optimizer: Literal["sobol", "nsga2"] = Field("sobol", description="sobol: the paper's sample; nsga2: NSGA-II")
    optimizer_population: int = Field(256, ge=8, le=100_000, description="NSGA-II population size")
    optimizer_budget: int = Field(4, ge=2, le=64, description="final run's budget, in Sobol budgets")
    # beyond the paper (wingopt.calibration.target; docs/calibration.md, "Calibrated on the
    # target"): after the search, this many front designs, drawn uniformly (seeded by
    # study.seed), are run through the solver at their trimmed points and the certificate's
    # global-joint quantile becomes their per-speed conformal quantile; the front is then
    # re-screened among the other front designs. 0: the paper's certificate
    target_calibration: int = Field(0, ge=0, le=100_000, description="front designs the certificate is calibrated on")
    # beyond the paper (wingopt.search.acquisition; docs/search.md, "Sequential
    # acquisition"): rounds of acquisition_batch geometries each, chosen by the declared
    # rule, solved at their trimmed points and added to the training rows (a share to the
    # calibration rows), the networks trained again (acquisition_epochs, warm start) and the
    # search run again; "equal": first drop rounds x batch x speeds training rows (seeded by
    # study.seed) and train the networks from scratch without them, so the study spends the
    # one-shot study's solver cases; "extra": keep them. Needs target_calibration > 0
    acquisition_rounds: int = Field(0, ge=0, le=20, description="acquisition rounds after the one-shot search")
    acquisition_batch: int = Field(64, ge=1, le=100_000, description="geometries acquired per round")
    acquisition_calibration_share: float = Field(0.25, ge=0, lt=1, description="share of them to calibration")
    acquisition_epochs: int = Field(15, ge=1, le=100_000, description="warm-start epochs per round")
    acquisition_budget: Literal["equal", "extra"] = Field("equal", description="equal: drop as many training cases")

    @model_validator(mode="after")
    def _consistent(self):
        from wingopt.search.mission import Mission

        try:
            Mission(self.weight, tuple(self.speeds), tuple(self.speed_weights), tuple(self.alpha_range))
        except ValueError as exc:
            raise ValueError(f"search: {exc}") from None
        if any(not 0 < t < 1 for t in self.sensitivity_lift_tolerances) or \
                any(not 0 < q < 100 for q in self.sensitivity_load_percentiles):
            raise ValueError("search: sensitivity lift tolerances must lie in (0, 1) and load percentiles in (0, 100)")
        for name, values in (("sensitivity_lift_tolerances", [100 * t for t in self.sensitivity_lift_tolerances]),
                             ("sensitivity_load_percentiles", self.sensitivity_load_percentiles)):
            if len({round(v, 6) for v in values}) != len(values):
                raise ValueError(f"search.{name} holds the same value twice: {getattr(self, name)}")
        if self.target_calibration and self.method != "global_joint":
            raise ValueError("search.target_calibration replaces the global_joint quantile; it needs "
                             f"search.method = global_joint, not {self.method}")
        if self.acquisition_rounds and (not self.target_calibration or self.optimizer != "sobol"):
            raise ValueError("search.acquisition_rounds needs search.target_calibration > 0 (a model that chose its "
                             "data is certified on its own front) and search.optimizer = sobol")
        if self.method == "weighted_joint" and self.optimizer != "sobol":
            raise ValueError("search.method = weighted_joint needs search.optimizer = sobol (its density ratio is "
                             "fitted to the Sobol sample's operating points)")
        return self


class FreezeSettings(Strict):
    """The frozen representatives (paper App. E, Eq. E11–E13)."""

    designs: int = Field(20, ge=4, le=1000, description="representatives frozen (minima, knee, farthest points)")
    # beyond the paper: the front audit (docs/search.md, "The front audit"): after the
    # representatives, up to `audit` front designs that were not frozen, drawn uniformly
    # without replacement by a generator seeded with `audit_seed`, are frozen as well and
    # verify runs the solver at their operating points (0: no audit)
    audit: int = Field(200, ge=0, le=100_000, description="front designs not frozen that verify audits")
    audit_seed: int = Field(0, ge=0, description="seed of the front audit's draw")
