"""``StopAt``: a callback that sends this process SIGTERM at a step, the way a user stops a trainer (run-integrity
and rollout-switch tests)."""

from __future__ import annotations

import os
import signal

from stable_baselines3.common.callbacks import BaseCallback


class StopAt(BaseCallback):
    """SIGTERM to this process once ``num_timesteps`` reaches ``step``: the trainer checkpoints and stops."""

    def __init__(self, step: int) -> None:
        super().__init__()
        self.step, self.sent = step, False

    def _on_step(self) -> bool:
        if not self.sent and self.model.num_timesteps >= self.step:
            self.sent = True
            os.kill(os.getpid(), signal.SIGTERM)
        return True
