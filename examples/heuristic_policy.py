"""A trivial heuristic agent for ``tolman evaluate`` (README, "Evaluate your own agent"): walk straight, turn at
random when a wall stops you. It sees only the frames, none of the env's privileged info. Evaluate it with::

    tolman evaluate --env Tolman/CrossMaze-v0 --env-kwargs '{"held_out_goal": 2}' \\
        --policy examples/heuristic_policy.py:BumpTurn --out results/external/bump-turn__s0

(``python -m tolman.agents.evaluate.cli`` takes the same arguments.)
"""

import numpy as np


class BumpTurn:  # forward until the frame stops changing (a wall), then a random turn
    label = "bump-turn"  # its leaderboard recipe: external:bump-turn

    def reset(self, seed):  # a new episode
        self.rng, self.last = np.random.default_rng(seed), None

    def act(self, obs, info):  # obs: the HxWx3 frame; 0 forward, 1 turn left, 2 turn right
        blocked = self.last is not None and np.array_equal(obs, self.last)
        self.last = obs
        if blocked or self.rng.random() < 0.05:  # and 5 % random turns on the way
            return int(self.rng.integers(1, 3))
        return 0
