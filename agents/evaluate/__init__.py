"""``tolman evaluate``: an agent you bring (a policy object, an SB3 model, a series of checkpoints) on the trainer's
held-out protocol, into a RUN_DIR ``tolman leaderboard`` reads. The policy interface: :mod:`.policies`; the RUN_DIR
and its manifest: :mod:`.runner`."""

from tolman.agents.evaluate.policies import Policy, RandomPolicy, load_policy
from tolman.agents.evaluate.runner import EvaluateResult, evaluate_agent

__all__ = ["EvaluateResult", "Policy", "RandomPolicy", "evaluate_agent", "load_policy"]
