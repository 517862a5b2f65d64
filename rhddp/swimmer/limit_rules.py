"""Rules for the swimmer's angular-velocity limit that act before a joint is fast
(docs/design.md §5, "Limits"; the divergence study's check of them,
``python -m analysis.studies.divergence.limit_rules``).

The pipeline's rule (``zero``, :func:`rhddp.controller.apply_limits`) withholds a torque only
once its joint's relative angular velocity is beyond the limit. The two alternatives here
look at the step the torques would cause:

- ``scaled``: all torques scaled by the largest factor in ``[0, 1]`` that keeps every joint's
  relative angular velocity after the step within ``max(L, |passive|)`` (``passive``: the
  velocity the step reaches with zero torque), the step linearised in the torques at zero
  torque (:meth:`rhddp.swimmer.Swimmer.step_internal_jacobians`);
- ``lookahead``: the pipeline's rule applied also to the relative velocities the step with the
  commanded torques would reach (a torque that would drive its joint past the limit is zeroed).

:class:`RuledController` wraps a controller (without limits) with one of them; a torque limit,
if any, is applied after the rule. The study found both worse than ``zero``
(docs/studies/divergence.md, "Rejected: rules that act before a joint is fast").
"""

from __future__ import annotations

import torch

from rhddp.controller import Control, Controller
from rhddp.settings import Limits
from rhddp.swimmer.coordinates import internal_slices

#: The angular-velocity limit's rules, the pipeline's (:func:`rhddp.controller.apply_limits`)
#: first.
RULES = ("zero", "scaled", "lookahead")


def _rel(w: torch.Tensor) -> torch.Tensor:
    return w[..., 1:] - w[..., :-1]


def scaled(swimmer, z: torch.Tensor, u: torch.Tensor, limit: float) -> torch.Tensor:
    """The ``scaled`` rule (module docstring) on torques ``u (B, m)`` at internal states
    ``z (B, nz)``."""
    s = internal_slices(swimmer.n_links)["ANGVEL"]
    zn, _, Fu = swimmer.step_internal_jacobians(z, torch.zeros_like(u))
    y0 = _rel(zn[..., s])
    J = Fu[..., s, :]
    g = ((J[..., 1:, :] - J[..., :-1, :]) @ u[..., None])[..., 0]  # y(a) = y0 + a g
    hi, lo = y0.clamp(min=limit), y0.clamp(max=-limit)
    inf = torch.full_like(g, float("inf"))
    a = torch.minimum(torch.where(g > 0, (hi - y0) / g, inf),
                      torch.where(g < 0, (lo - y0) / g, inf)).amin(-1).clamp(0, 1)
    return u * a[..., None]


def lookahead(swimmer, z: torch.Tensor, u: torch.Tensor, limit: float) -> torch.Tensor:
    """The ``lookahead`` rule (module docstring)."""
    s = internal_slices(swimmer.n_links)["ANGVEL"]
    r = _rel(swimmer.step_internal(z, u, check=False)[..., s])
    r0 = _rel(z[..., s])
    pump = ((r.abs() > limit) & (u * r < 0)) | ((r0.abs() > limit) & (u * r0 < 0))
    return torch.where(pump | ~torch.isfinite(r), torch.zeros_like(u), u)


def check_rule(rule: str) -> None:
    if rule not in RULES:
        raise ValueError(f"limit rule must be one of {RULES}, got {rule!r}")


class RuledController:
    """``controller`` (without limits of its own) with the angular-velocity limit of
    ``limits`` applied by ``rule`` (``scaled`` or ``lookahead``), then its torque limit."""

    def __init__(self, controller: Controller, swimmer, limits: Limits, rule: str) -> None:
        check_rule(rule)
        if rule == RULES[0]:
            raise ValueError(f"rule {rule!r} is the controller's own limit "
                             "(rhddp.controller.apply_limits): pass it the limits instead")
        if limits.angular_velocity is None:
            raise ValueError(f"limit rule {rule!r} needs an angular-velocity limit, got "
                             f"{limits}")
        self.controller, self.swimmer, self.rule = controller, swimmer, rule
        self.limit, self.torque = float(limits.angular_velocity), limits.torque
        self._fn = scaled if rule == "scaled" else lookahead

    def __call__(self, z: torch.Tensor) -> Control:
        out = self.controller(z)
        z64 = z.to(self.swimmer.dtype)
        u = self._fn(self.swimmer, z64, out.u.to(self.swimmer.dtype), self.limit)
        if self.torque is not None:
            u = u.clamp(-self.torque, self.torque)
        return Control(u=u, index=out.index)
