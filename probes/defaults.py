"""Protocol values the probes and their command line share, importable without torch or SB3 (so ``tolman --help``
and the other subcommands do not pay for the probes' imports)."""

from __future__ import annotations

__all__ = ["RHO", "TERMS"]

#: Loss terms of the frozen-batch PPO objective: ``loss = policy_loss + vf_coef·value_loss − ent_coef·entropy``.
TERMS: tuple[str, ...] = ("loss", "policy_loss", "value_loss", "entropy")
#: The paper's sharpness radius (SAM, p = q = 2).
RHO = 0.02
