"""Protocol values the probes and their command line share, importable without torch or SB3 (so ``tolman --help``
and the other subcommands do not pay for the probes' imports)."""

from __future__ import annotations

__all__ = ["ACTIONS_CSV", "CHOICE_CSV", "FINAL_EVAL_CSV", "GOAL_USE_CSV", "MAP_DECODING_CSV", "RHO", "RNN_DISTANCE_CSV",
           "SHARPNESS_CSV", "TERMS"]

#: Loss terms of the frozen-batch PPO objective: ``loss = policy_loss + vf_coef·value_loss − ent_coef·entropy``.
TERMS: tuple[str, ...] = ("loss", "policy_loss", "value_loss", "entropy")
#: The paper's sharpness radius (SAM, p = q = 2).
RHO = 0.02

#: The CSV each one-table probe writes into ``RUN_DIR/probes/`` (one row per checkpoint step, a ``step`` column).
#: The probe modules write under these names (each as its ``CSV``) and ``tolman sweep`` looks for them there
#: (``agents/sweep/probes.py``), so they live here, where reading them costs no torch import.
SHARPNESS_CSV = "sharpness.csv"
RNN_DISTANCE_CSV = "rnn_distance.csv"
ACTIONS_CSV = "action_frequency.csv"
MAP_DECODING_CSV = "map_decoding.csv"
CHOICE_CSV = "choice.csv"
FINAL_EVAL_CSV = "final_eval.csv"
GOAL_USE_CSV = "goal_use.csv"
