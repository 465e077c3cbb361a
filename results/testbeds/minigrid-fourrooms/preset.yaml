# MiniGrid FourRooms (issue 25): the empty 8x8 room saturated under all three schedules at 200k
# (results/testbeds/README.md), so it could not order them. FourRooms (19x19, four rooms joined by gaps, random
# start and goal each episode, 100-step episodes) is the standard harder map. The Manhattan potential ignores the
# walls, so Only Dense can be misled into a wall between the agent and the goal: a test of shaping that is not
# the optimal value. Only Sparse (the env's own reward), Only Dense, S2D-C1 (the paper's Gridworld C1: 12 % of the
# budget), 3 seeds, 200k steps, the recipe's `vector` section (SB3 PPO), one core per trial.
description: "MiniGrid-FourRooms x sparse/dense/s2d-c1 x seeds 0-2, 200k, Manhattan potential"
wall_time: "not measured; the empty 8x8 room's runs took about 4 min each at 200k"
recipe: default
cpus_per_trial: 1
train: {potential: "tolman.testbeds:minigrid_manhattan", success: "tolman.testbeds:terminated_with_reward"}
grid:
  - envs: [{id: "tolman.testbeds:Testbed/MiniGrid-v0", kwargs: {grid: MiniGrid-FourRooms-v0}}]
    schedules: [sparse, dense, s2d-c1]
    seeds: 0-2
    steps: 200k
