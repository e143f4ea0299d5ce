"""The base of every settings model: strict, frozen, finite.

A leaf module (pydantic only), so that each domain package declares its own settings
(``wingopt/solver/settings.py``, ``surrogate/``, ``calibration/``, ``search/``) without
importing the pipeline layer, which composes them into a preset
(``wingopt/pipeline/presets.py``).
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class Strict(BaseModel):
    #: ``allow_inf_nan=False``: NaN and infinities (``--set train.ridge_alpha=Infinity``)
    #: are refused when the settings are read, before anything is recorded or hashed.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
