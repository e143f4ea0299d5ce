"""Settings of the surrogates: the networks, the ridge and the priors (``[train]``) and the
LightGBM baselines (``[lightgbm]``)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from wingopt.settingsbase import Strict


class TrainSettings(Strict):
    """Networks and ridge (SPEC §6, paper App. B); defaults are the paper's values."""

    members: int = Field(5, ge=2, le=64, description="ensemble members")
    epochs: int = Field(12, ge=1, le=10_000)
    batch_size_cpu: int = Field(4096, ge=8, le=1 << 20)
    batch_size_cuda: int = Field(8192, ge=8, le=1 << 20)
    lr: float = Field(2e-3, gt=0, le=1.0)
    weight_decay: float = Field(1e-5, ge=0, le=1.0)
    smooth_l1_delta: float = Field(0.5, gt=0, le=1e3)
    ridge_alpha: float = Field(1e-4, ge=0, le=1e6)
    #: cpu | cuda | auto (CUDA when present). Results differ between devices in the last
    #: bits, so the device is a parameter, and the one used is recorded in the metrics.
    device: Literal["cpu", "cuda", "auto"] = "cpu"
    #: Beyond the paper: closed-form baselines the surrogates learn the correction
    #: to (``wingopt.surrogate.priors.GROUPS``); empty is the paper's models.
    priors: list[Literal["lift_slope", "induced_drag", "lever_arm", "root_loads", "dimensional", "tail", "camber"]] = Field(
        [], description="physics priors (residual baselines) of the surrogates")
    #: With ``priors``: what the correction the models learn is scaled by. ``label``: the
    #: labels' training sd (the first extended runs); ``residual``: each target's own
    #: correction sd on the training rows, so every target's correction is learned at unit
    #: scale (``docs/surrogate.md``). Without priors it changes nothing.
    prior_scaling: Literal["label", "residual"] = Field(
        "label", description="scale of the learned correction with train.priors: label sd or residual sd")
    #: What the ensemble's aero/load head sees: the six similarity parameters of inviscid
    #: flow (the paper), or those and ``V, mac, S`` (``viscous``, beyond the paper: the
    #: total drag's profile and parasite parts depend on the Reynolds number and on the
    #: wing's size against the fixed fuselage and tails; ``wingopt.surrogate.nets.AERO_INPUTS``)
    aero_inputs: Literal["similarity", "viscous"] = Field(
        "similarity", description="inputs of the ensemble's aero/load head: similarity (paper) or viscous")

    @model_validator(mode="after")
    def _distinct_priors(self):
        if len(set(self.priors)) != len(self.priors):
            raise ValueError(f"train.priors names a prior twice: {self.priors}")
        return self



class LightGBMSettings(Strict):
    """The 16 LightGBM baseline regressors (paper App. B)."""

    n_trees: int = Field(150, ge=1, le=100_000)
    learning_rate: float = Field(0.05, gt=0, le=1.0)
    num_leaves: int = Field(31, ge=2, le=131_072)
    min_child_samples: int = Field(20, ge=1, le=1_000_000)
    feature_fraction: float = Field(0.9, gt=0, le=1.0)
    lambda_l2: float = Field(1e-4, ge=0, le=1e6)
