"""The descent's step rule and its constants (docs/geometry.md, "The descent")."""

from __future__ import annotations

from dataclasses import dataclass

from escort.errors import ShapeError
from escort.geometry.checks import as_count, as_nonnegative, as_positive

__all__ = ["STEP_RULES", "DescentParams"]

#: The descent's step rules: the variable step (default) and the thesis's Euler step of (4.15).
STEP_RULES = ("newton", "sliding")


@dataclass(frozen=True)
class DescentParams:
    """How the descent (4.12)-(4.18) steps; :meth:`checked` validates user values."""

    step: str = "newton"  # "newton" (variable step lengths) or "sliding" ((4.15), Euler)
    iterations: int = 1  # descent iterations (sub-steps) per update
    k1: float = 2.0  # [m/s] boundary gain K1 of (4.15), "sliding" only
    k2: float = 2.0  # [m/s] sliding gain K2 of (4.15), "sliding" only
    project: bool = True  # report psi Newton-projected onto the boundary ("newton": always)
    step_cap: float = 0.5  # "newton" trust-radius ceiling, times the obstacle's bounding radius
    damping: float = 1e-9  # Levenberg-Marquardt term of the "newton" metric [-]

    @property
    def newton(self) -> bool:
        """Whether the step is the variable ``"newton"`` one."""
        return self.step == "newton"

    @property
    def order(self) -> int:
        """Derivatives the step needs: 2 (Hessians) for ``"newton"``, 1 for ``"sliding"``."""
        return 2 if self.newton else 1

    def checked(self, owner: str) -> DescentParams:
        """These parameters validated and normalized (int, floats, bool), or
        :class:`ShapeError` naming ``owner`` and the parameter."""
        if self.step not in STEP_RULES:
            raise ShapeError(f"{owner}: step must be one of {STEP_RULES}, got {self.step!r}")
        return DescentParams(
            self.step,
            as_count(self.iterations, f"{owner}: iterations"),
            as_positive(self.k1, f"{owner}: k1"),
            as_positive(self.k2, f"{owner}: k2"),
            bool(self.project),
            as_positive(self.step_cap, f"{owner}: step_cap"),
            as_nonnegative(self.damping, f"{owner}: damping"),
        )
