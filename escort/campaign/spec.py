"""Campaign files, and the campaign a command line asks for (docs/campaign.md).

A campaign file is TOML::

    [campaign]
    family = "feasible"     # the envelope it starts from: "feasible" or "stress"
    n = 200                 # scenes
    seed = 7                # the generator's seed
    duration = 5.0          # simulated time of each scene [s]
    timeout_s = 600.0       # wall time a scene may take before it is killed [s]
    keep_worst = 10         # run directories kept for the worst scenes that did not fail
    keep_per_class = 3      # and for this many failures of each failure class
    max_kept_runs = 50      # but never more run directories than this in all

    [envelope]              # any field of escort.campaign.envelope.Envelope, overriding
    followers = ["kr16"]    # the family's value
    max_speed_mps = 1.0

Unknown keys and bad values stop with the file, the field and its line (exit status 2).
``escort campaign run FAMILY`` with FAMILY ``feasible`` or ``stress`` is the same with the
defaults below; ``--n``, ``--seed``, ``--duration`` and ``--timeout`` override the file.
"""

from __future__ import annotations

import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from escort.campaign.envelope import FAMILIES, Envelope
from escort.errors import ScenarioError, UsageError
from escort.sim.scenario import locate

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["DEFAULT_DURATION", "MIN_DURATION", "Campaign", "resolve_campaign"]

#: Simulated time [s] of a campaign scene unless asked otherwise.
DEFAULT_DURATION = 5.0

#: Shortest scene [s]: the generator places obstacles against two or more samples of the
#: 10 Hz plan (escort.campaign.layout.PLAN_RATE_HZ).
MIN_DURATION = 0.1


class _CampaignTable(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)

    family: Literal["feasible", "stress"] = "feasible"
    n: int = Field(default=100, ge=1)
    seed: int = Field(default=0, ge=0)
    duration: float = Field(default=DEFAULT_DURATION, ge=MIN_DURATION)
    timeout_s: float = Field(default=600.0, gt=0)
    keep_worst: int = Field(default=10, ge=0)
    keep_per_class: int = Field(default=3, ge=0)
    max_kept_runs: int = Field(default=50, ge=0)


class _CampaignFile(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)

    campaign: _CampaignTable = _CampaignTable()
    envelope: dict = {}


@dataclass(frozen=True)
class Campaign:
    """A resolved campaign: the family's name and its (overridden) ``envelope``, the count,
    seed, scene duration [s], per-scene timeout [s], the worst scenes and the failures per
    class whose run directories are kept, and the most run directories kept in all."""

    family: str
    envelope: Envelope
    n: int
    seed: int
    duration: float
    timeout_s: float = 600.0
    keep_worst: int = 10
    keep_per_class: int = 3
    max_kept_runs: int = 50

    def description(self) -> dict:
        """The JSON description stored in campaign.json (the count excepted, it may grow)."""
        out = asdict(self)
        out["envelope"] = self.envelope.model_dump(mode="json")
        return out


def _fail(path: Path, text: str, where: list, message: str) -> ScenarioError:
    line = locate(text, where)
    dotted = ".".join(str(p) for p in where)
    return ScenarioError(f"{path}" + (f", line {line}" if line else "") + f": {dotted}: {message}")


def _read_file(path: Path) -> tuple[_CampaignTable, Envelope]:
    try:
        text = path.read_text()
        data = tomllib.loads(text)
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read the campaign file: {exc.strerror}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: TOML syntax error: {exc}") from exc
    try:
        spec = _CampaignFile.model_validate(data)
    except ValidationError as exc:
        error = exc.errors()[0]
        raise _fail(path, text, [str(p) for p in error["loc"]], error["msg"]) from None
    base = FAMILIES[spec.campaign.family].model_dump()
    try:
        envelope = Envelope.model_validate(base | spec.envelope)
    except ValidationError as exc:
        error = exc.errors()[0]
        where = ["envelope", *(str(p) for p in error["loc"])]
        raise _fail(path, text, where, error["msg"]) from None
    return spec.campaign, envelope


def resolve_campaign(
    family: str,
    *,
    n: int | None = None,
    seed: int | None = None,
    duration: float | None = None,
    timeout_s: float | None = None,
) -> Campaign:
    """The campaign of a FAMILY argument (a family name or a campaign file) with the command
    line's overrides."""
    if family in FAMILIES:
        table, envelope = _CampaignTable.model_validate({"family": family}), FAMILIES[family]
    elif Path(family).suffix == ".toml" or Path(family).exists():
        table, envelope = _read_file(Path(family))
    else:
        raise UsageError(
            f"FAMILY: {family!r} is neither a family ({', '.join(FAMILIES)}) nor a campaign file"
        )
    for flag, value in (("--n", n), ("--timeout", timeout_s)):
        if value is not None and not value > 0:
            raise UsageError(f"{flag}: must be positive, got {value}")
    if seed is not None and seed < 0:
        raise UsageError(f"--seed: must be >= 0 (numpy's seeds are), got {seed}")
    if duration is not None and not duration >= MIN_DURATION:
        raise UsageError(f"--duration: a scene lasts at least {MIN_DURATION} s, got {duration}")
    return Campaign(
        family=table.family,
        envelope=envelope,
        n=table.n if n is None else int(n),
        seed=table.seed if seed is None else int(seed),
        duration=table.duration if duration is None else float(duration),
        timeout_s=table.timeout_s if timeout_s is None else float(timeout_s),
        keep_worst=table.keep_worst,
        keep_per_class=table.keep_per_class,
        max_kept_runs=table.max_kept_runs,
    )
