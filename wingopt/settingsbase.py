"""The base of every settings model: strict, frozen, finite.

A leaf module (pydantic only), so that each domain package declares its own settings
(``wingopt/solver/settings.py``, ``surrogate/``, ``calibration/``, ``search/``) without
importing the pipeline layer, which composes them into a preset
(``wingopt/pipeline/presets.py``).
"""

from __future__ import annotations

from typing import ClassVar

from pydantic import BaseModel, ConfigDict, model_serializer


class Strict(BaseModel):
    #: ``allow_inf_nan=False``: NaN and infinities (``--set train.ridge_alpha=Infinity``)
    #: are refused when the settings are read, before anything is recorded or hashed.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    #: Settings added after studies were locked: each enters the dump (so the params hash)
    #: only away from its default, so a study locked before it existed, every faithful one
    #: with the default, keeps its hash (the settings' counterpart of a stage's
    #: ``added_later``).
    later_settings: ClassVar[tuple[str, ...]] = ()

    @model_serializer(mode="wrap")
    def _omit_added_later_defaults(self, handler):
        d = handler(self)
        for name in self.later_settings:
            if name in d and getattr(self, name) == type(self).model_fields[name].default:
                d.pop(name)
        return d
