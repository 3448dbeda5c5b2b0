"""What :meth:`ikkt.Demonstration.validate` reports: constraint violations and joint limits."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..evaluation import TermViolation


@dataclass
class ValidationReport:
    """What :meth:`Demonstration.validate` found.

    Attributes:
        name: the demonstration's name.
        tol: the tolerance used.
        constraints: per constraint term.
        joint_limit_violations: per joint name: largest excursion beyond its limits [rad or m]
            (only joints that leave their limits by more than ``tol``).
    """

    name: str
    tol: float
    constraints: list[TermViolation] = field(default_factory=list)
    joint_limit_violations: dict[str, tuple[float, int]] = field(default_factory=dict)

    @property
    def max_violation(self) -> float:
        """Largest violation over all constraint terms (0 with none)."""
        return max((c.max_violation for c in self.constraints), default=0.0)

    @property
    def ok(self) -> bool:
        """No constraint and no joint limit violated by more than ``tol``."""
        return self.max_violation <= self.tol and not self.joint_limit_violations

    def problems(self) -> list[str]:
        """One sentence per violation above ``tol``, naming the term and time step."""
        out = [
            f"{self.name}: constraint {c.term!r} ({c.kind}) violated by {c.max_violation:.3g} "
            f"at t={c.time} (row {c.row})"
            for c in self.constraints
            if c.max_violation > self.tol
        ]
        out += [
            f"{self.name}: joint {j!r} outside its limits by {v:.3g} at t={t}"
            for j, (v, t) in self.joint_limit_violations.items()
        ]
        return out

    def summary(self) -> str:
        """Human-readable lines."""
        if self.ok:
            return f"{self.name}: OK (max constraint violation {self.max_violation:.2e})"
        return "\n".join(self.problems())
