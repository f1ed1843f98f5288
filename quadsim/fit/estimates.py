"""What a fit finds: each quantity with its standard error and how it was found (or why not)."""

from __future__ import annotations

from dataclasses import dataclass

from quadsim.profiles import Profile


@dataclass(frozen=True)
class Estimate:
    """One identified (or not) quantity: value and sigma (its standard error) in the unit of its
    profile key, a scalar or a tuple; `how` says how it was found, or why not and what flight
    would identify it."""

    key: str
    value: object
    sigma: object
    identified: bool
    how: str


@dataclass(frozen=True, eq=False)
class FitResult:
    """What fit_profile found: `estimates` by profile key (the parameters it tried), `checks`
    (quantities no profile key holds that test the fit: the rotational gain, the thrust axis'
    tilt), `residuals` (RMS of each equation's residual, unit in the name), the logs, and
    `problems`, one line each for what a log lacks."""

    estimates: dict[str, Estimate]
    checks: dict[str, Estimate]
    residuals: dict[str, float]
    logs: tuple[str, ...]
    problems: tuple[str, ...]
    base: Profile
    seconds: float
    mass: float | None = None  # the weighed take-off mass given, kg

    @property
    def identified(self) -> list[str]:
        return [k for k, e in self.estimates.items() if e.identified]

    @property
    def not_identified(self) -> list[str]:
        return [k for k, e in self.estimates.items() if not e.identified]
