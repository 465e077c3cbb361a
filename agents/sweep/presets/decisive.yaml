# decisive: the pre-registered grid of issue 26, committed before its first trial. It asks the paper's question on
# the four maze rows of its table (Cross Maze 0, 1, 2 and Playroom) with every schedule, on the recipe issue 23 made
# the default (candidate K: gae_lambda 0.99, the forward action prior, an entropy bonus below 0.5 nats and
# prior_kl 0.03; results/tuning-maze), and decides by time-to-learn, the paper's sample-efficiency claim.
#
# Design
# * Envs: CrossMaze with held_out_goal 0, 1 and 2 (the table's three rows), and the Playroom; 250k steps each, the
#   budget at which the default learned the cross maze (goal 2) in every K run so far and met the playroom's
#   length goal at 5 of 5 seeds. C1/C2/C3 scale with the budget: 25k / 50k / 75k.
# * Schedules: all 8 of the paper's plus rnd (9), seeds 0-2 in every cell; seeds 3-7 more for the primary
#   contrasts' three schedules (sparse, dense, s2d-c2) on Cross Maze 0, so they have 8 seeds each.
# * Seeds pair the schedules: a seed fixes the initialisation and the evaluation episodes, and S2D shares Only
#   Sparse's trajectory up to T. The paired contrasts (tolman leaderboard --paired-csv) use that.
# * Evaluation: small and often, large at the end.
#   - every 10k steps (25 evaluations), 12 episodes (4 per goal), each capped at the tight limit of 500 steps
#     (eval_episode_limit), so an evaluation costs at most 6,000 steps and time-to-learn is resolved to 10k
#     (the K tuning runs evaluated every 25k at a 5,000-step cap);
#   - the final checkpoint: `final-eval`, 32 episodes per goal (96), capped at 500, on episodes of their own
#     seed (tolman probe final-eval): the rows beside the paper's figures (final_eval_success, exact CIs).
# * Primary measure: time-to-learn, the first evaluation with success within 500 steps >= 0.75 on the trained goals
#   (cross maze: --goal train), censored at the budget (docs/statistics.md).
# * Primary contrasts (Holm over these two, alpha 0.05), on Cross Maze 0, the row with the paper's largest S2D
#   margins (S2D-C2 81.9 vs Only Dense 67.3, Only Sparse 64.9): S2D-C2 vs Only Dense and S2D-C2 vs Only Sparse,
#   log-rank on time-to-learn. Every other row and contrast is secondary (reported, uncorrected); so are the paired
#   contrasts of final_eval_success.
#
# Power (tolman power, docs/statistics.md: a bootstrap of measured runs; the method arm's event times scaled by the
# effect and rounded up to a 10,240-step grid, censored runs kept censored, detection at alpha / 2, Holm's first
# step of two), 2000 simulations per cell. Baseline: the K runs of Cross Maze 2 measured so far.
#   Only Dense (seeds 0, 1, 2, 5; first >= 0.75 at 75,776-150,528, all learned):
#     seeds per arm   effect 0.75   0.67 (1.5x)   0.5 (2x)   0.33 (3x)
#     3               0.09          0.18          0.41       0.43
#     5               0.11          0.31          0.79       0.97
#     8               0.26          0.57          0.97       1.00
#     10              0.37          0.70          0.99       1.00
#   Only Sparse (seeds 0, 1, 2; 50,176-175,104, wider): 8 seeds 0.13 / 0.13 / 0.33 / 0.88, 10 seeds 0.45 at 2x.
# So the primary cells' 8 seeds detect a 2x faster S2D-C2 against Only Dense (0.97) and miss a 1.5x one (0.57);
# against Only Sparse only a 3x one (0.88). The 3-seed cells detect nothing smaller than 3x at 0.8: they are
# descriptive (our figure beside the paper's). The baselines are 4 and 3 runs; re-run on all K runs before the
# first trial (the commands below) and update this table if it moves.
#
# Wall time, from measured per-trial times of the default (one trial per core, two at a time): 15 min per cross-maze
# trial (12.7-16.9, 9 runs), 21.5 min per playroom trial (20.3-22.8, 5 runs), about 0.5 min for final-eval:
# (96 x 15.5 + 27 x 22) / 2 = about 17 h on 2 cores, an hour more than the issue's "about 16 hours"; the eight
# Cross Maze 0 seeds of the primary schedules are that hour.
#
# Run in resumable chunks (a re-run skips complete trials and resumes interrupted ones), every chunk on the same
# code: from a frozen install of one commit, so the leaderboard pools the trials without --pool-versions (it refuses
# runs of different code versions otherwise):
#   pip install --no-deps --target /work/frozen/decisive .    (once, at the commit that starts the grid)
#   PYTHONPATH=/work/frozen/decisive python -m tolman.cli sweep --preset decisive --out runs/decisive \
#     --export results/decisive --workers 2
# The primary analysis, as registered (the preset's `analysis` fills --learned, --goal and --primary):
#   tolman leaderboard results/decisive/Tolman-CrossMaze-v0__held_out_goal=0__* --preset decisive \
#     -o results/decisive/cm0/leaderboard.csv --survival-csv results/decisive/cm0/ttl.csv \
#     --paired-csv results/decisive/cm0/paired.csv --km-plot results/decisive/cm0/km.png
# Power, re-run: tolman leaderboard results/tuning-maze/runs-K results/tuning-maze/runs-walltime-K
#   results/tuning-maze/runs-K-more --goal train --pool-versions -o /tmp/k/lb.csv --survival-csv /tmp/k/ttl.csv, then
#   tolman power /tmp/k/ttl.csv --schedule dense --seeds 3,5,8,10 --effects 1,0.75,0.67,0.5,0.33 --holm-m 2
#   --eval-every 10240 -o /tmp/k/p.csv (and --schedule sparse)
description: "CrossMaze held out 0/1/2 + Playroom, 250k, 9 schedules x seeds 0-2, + seeds 3-7 of sparse/dense/s2d-c2 on Cross Maze 0; time-to-learn primary"
wall_time: "about 17 hours on 2 CPU cores (123 trials; 15 min per cross-maze trial, 21.5 per playroom trial, one per core, measured on the K tuning runs)"
recipe: default
cpus_per_trial: 1
probes: [final-eval]
train: {eval_every: 10000, eval_episode_limit: 500}
analysis:
  learned: success_tight>=0.75
  goal: train
  primary: [s2d-c2:dense, s2d-c2:sparse]
  alpha: 0.05
grid:
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 0}}
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 1}}
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
      - Tolman/Playroom-v0
    schedules: all
    seeds: 0-2
    steps: 250k
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 0}}
    schedules: [sparse, dense, s2d-c2]
    seeds: 3-7
    steps: 250k
