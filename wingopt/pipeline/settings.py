"""Settings the pipeline's own stages read: the study's seed and size, sampling, execution
resources, ingest and split; and the partition sizes of paper Table 4."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator

from wingopt.conventions import N_OOD_CATEGORIES, PAPER_CASES, PAPER_PARTITIONS
from wingopt.errors import ConfigError, printable
from wingopt.settingsbase import Strict


class StudySettings(Strict):
    """The study's seed and size; the defaults are the paper's (150,000 cases)."""

    seed: int = Field(20260612, ge=0)
    n_cases: int = Field(150_000, ge=300, le=10_000_000, description="database size; partitions scale with it (paper Table 4)")
    #: Where the parent study (``study.json`` lineage) is now, if its folder moved; read by
    #: the lineage checks only (``wingopt.pipeline.rows``), so it is not hashed (``exclude``).
    parent: str = Field("", exclude=True, description="absolute path of the parent study, if it moved")

    @field_validator("parent")
    @classmethod
    def _absolute_parent(cls, v: str) -> str:
        if v and not Path(v).expanduser().is_absolute():
            raise ValueError(f"study.parent must be an absolute path, not {printable(v)!r}")
        return v


class GenerateSettings(Strict):
    sampler: Literal["sobol", "lhs"] = "sobol"


#: ``[scheme://]host:port`` of a Dask scheduler: a host name, an IPv4 address or an IPv6
#: address in brackets, and a port (what ``distributed`` can connect to).
_DASK_ADDRESS = re.compile(r"^(?:(?:tcp|tls|ucx|ws|wss)://)?(?:[A-Za-z0-9](?:[A-Za-z0-9.-]*[A-Za-z0-9])?"
                           r"|\[[0-9A-Fa-f:.]+\]):(\d{1,5})$")


class ExecutionSettings(Strict):
    executor: Literal["local", "inline", "dask"] = "local"
    workers: int = Field(2, ge=1, le=256)
    batch_size: int = Field(16, ge=1, le=4096)
    chunk_size: int = Field(250, ge=1, le=100_000)
    #: empty: a local Dask cluster; else ``[tcp://]host:port`` of an existing scheduler
    dask_scheduler: str = ""

    @field_validator("dask_scheduler")
    @classmethod
    def _scheduler_address(cls, value: str) -> str:
        """A malformed address is refused when the settings are read, not when a stage runs."""
        if value == "":
            return value
        m = _DASK_ADDRESS.match(value)
        if m is None or not 0 < int(m.group(1)) < 65536:
            raise ValueError(f"not a Dask scheduler address: {printable(value)!r} (expected [tcp://]host:port, "
                             "e.g. tcp://10.0.0.5:8786, or empty for a local cluster)")
        return value


class IngestSettings(Strict):
    source: str = ""
    format: Literal["wingopt", "tornado"] = "wingopt"
    rtol: float = Field(1e-9, gt=0, le=1e-3)
    #: "as_given": the tables' CD is the database's; "induced": a total-drag table's
    #: induced part (its CD_induced), so that a faithful study can run on the solver tables
    #: of a total-drag study (beyond the paper; ``wingopt.data.drag``)
    drag: Literal["as_given", "induced"] = "as_given"


class SplitSettings(Strict):
    strata_bins: int = Field(4, ge=1, le=10)


def partition_sizes(n_cases: int) -> dict[str, int]:
    """Partition sizes in the proportions of paper Table 4; training takes the remainder.

    The OOD size is a multiple of six (equal categories). 150,000 cases give exactly the
    paper's 73,000 / 15,000 / 15,000 / 15,000 / 20,000 / 12,000.
    """
    f = {k: v / PAPER_CASES for k, v in PAPER_PARTITIONS.items()}
    per_cat = max(1, round(n_cases * f["ood"] / N_OOD_CATEGORIES))
    sizes = {"ood": per_cat * N_OOD_CATEGORIES}
    for k in ("validation", "calibration", "id_test", "hidden"):
        sizes[k] = max(1, round(n_cases * f[k]))
    sizes["train"] = n_cases - sum(sizes.values())
    if sizes["train"] < 1:
        raise ConfigError(f"study.n_cases = {n_cases} is too small to partition")
    return {k: sizes[k] for k in PAPER_PARTITIONS}
