# decisive: the pre-registered grid of issue 26, committed before its first trial. It asks the paper's question on
# the four maze rows of its table (Cross Maze 0, 1, 2 and Playroom) with every schedule, on the recipe issue 23 made
# the default (candidate K: gae_lambda 0.99, the forward action prior, an entropy bonus below 0.5 nats and
# prior_kl 0.03; results/tuning-maze), and decides by time-to-learn, the paper's sample-efficiency claim.
#
# Design
# * Envs: CrossMaze with held_out_goal 0, 1 and 2 (the table's three rows), and the Playroom; 250k steps each, the
#   budget at which the default learned the cross maze (goal 2) in 19 of 20 K runs (ten seeds per schedule) and
#   met the playroom's length goal at 5 of 5 seeds. C1/C2/C3 scale with the budget: 25k / 50k / 75k.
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
# step of two), 2000 simulations per cell. Baseline: K's Cross Maze 2 runs at ten seeds per schedule
# (results/tuning-maze/runs-K, runs-walltime-K, runs-K-more; all 20 reached >= 0.75, at 25,600-175,104 steps):
#   seeds per arm   effect 0.75   0.67 (1.5x)   0.5 (2x)   0.33 (3x)        (Only Dense | Only Sparse baseline)
#   3               0.05 | 0.06   0.16 | 0.17   0.41 | 0.26   0.51 | 0.39
#   5               0.08 | 0.06   0.27 | 0.20   0.68 | 0.41   0.98 | 0.61
#   8               0.18 | 0.09   0.52 | 0.39   0.93 | 0.72   1.00 | 0.91
#   10              0.27 | 0.12   0.65 | 0.47   0.97 | 0.84   1.00 | 0.97
# So the primary cells' 8 seeds detect a 2x faster S2D-C2 against Only Dense (0.93) and, against Only Sparse (whose
# times spread wider), a 3x one (0.91; 2x at 0.72); neither a 1.5x one (0.52, 0.39). The 3-seed cells detect
# nothing below 3x at 0.8: they are descriptive (our figure beside the paper's). Re-run before the first trial if
# more K runs land (the commands below).
#
# Wall time, from measured per-trial times of the default (one trial per core, two at a time): 15.7 min per
# cross-maze trial on average (10.2-20.7, 20 runs, some beside other work), 21.5 min per playroom trial (20.3-22.8,
# 5 runs), about 0.5 min for final-eval:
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
