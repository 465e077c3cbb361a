# tolman's CPU-efficient recipe: the same learner (sb3-contrib's RecurrentPPO, as SequencePPO: only its minibatches
# differ) made cheap per step.
#
# Why each change (measured with `tolman bench train` and on RoomSeen, see docs/training.md):
# * CompactCNN (16-32 filters, 128 features) instead of NatureCNN (32-64-64, 512): the conv stack and its dense
#   layer are most of a forward/backward pass on a CPU.
# * Actor and critic LSTMs of 128 (sb3-contrib's default: two of 256).
# * 8 envs (the CPU count is the trainer's default): a policy forward costs about the same for 2 or 8 envs, so
#   8 envs of 128 steps give the same 1024-step rollout as the paper's 2 x 512 at a fraction of the time.
# * Minibatches of whole sequences, shuffled (`minibatch`, SequencePPO): each epoch deals the rollout's 32-step
#   chunks (each from its stored LSTM state) at random into 4 minibatches, for 4 epochs: 16 gradient steps per
#   rollout. sb3-contrib's own minibatches are contiguous env-major slices (one env's few episodes), which
#   collapsed learning on RoomSeen, so the previous default took the whole rollout as one batch for 8 epochs
#   (8 gradient steps); this one learns as well per step at about 0.4x the wall time (docs/training.md, "Re-tuning the
#   default": 3 seeds each). More aggressive updates (8 minibatches of 16-step chunks, or lr 5e-4) collapsed to
#   a policy that touches nothing with entropy 0.01; the rooms take lr 5e-4 with entropy 0.03 (below).
# * torch runs one thread in rollouts and 1 or all cores in updates (`threads`, the default of every recipe).

# Sections are env families (each MazeSpec's `family`): `maze` = CrossMaze, Playroom and the classic tests, `room` =
# the rooms. A section named by an env id would take precedence over its family's; `"*"` is the fallback for any
# other family.
#
# The maze section's exploration settings (results/tuning-maze/README.md, candidates A-K, 3+ seeds each, CrossMaze
# goal 2 held out, 250k steps):
# * gae_lambda 0.99, the paper code's value (this file had 0.95): with gamma 0.99 and lambda 0.95 credit reaches
#   back 20-100 steps, while a random walk's hitting times are thousands.
# * ent_coef 0.01 paid only below entropy_floor 0.5 nats, per state (candidate I; the paper's bonus is 0.005 on every
#   state): in a rollout without reward a two-sided bonus is the one gradient with a consistent sign, and Adam scales
#   it to full learning-rate steps however small its coefficient, so starved runs drifted back to a uniform walk
#   (entropy to ln 3) and stopped reaching the goals. The one-sided bonus leaves the prior's 0.82 nats alone;
#   without any bonus (candidate H) 3 of 8 runs ended near-deterministic on one arm; I learned both arms at those
#   three seeds and at two more (5 of 5). The playroom is not learned reliably by H, I or J (action_floor 0.1) yet:
#   results/tuning-maze/README.md, "The playroom".
# * action_prior [0.7, 0.15, 0.15]: the untrained policy goes forward with probability 0.7 (the action head's bias;
#   tolman.agents.learners.action_prior); such a walk reaches a trained goal within 5,000 steps in 0.83 of
#   episodes, a uniform one in 0.29. Every maze-family env has Discrete(3) forward / left / right.
# * prior_kl 0.03 (candidate K = I plus this key, since it learned 4 of 4 seeds where I learned 3): the loss gains
#   0.03 * KL(pi || action_prior), zero at the prior and a pull back to it elsewhere (tolman.agents.learners.prior_kl).
#   I's one failure in 8 runs starved by spinning in place (right 0.89, forward 0.01 at 126k), at the 0.47 nats its
#   floor allowed, with no force back to the forward walk; K learned that seed (dense 1) and ended at trained-goal
#   success within 500 steps 1.0 at all four seeds it ran (I: 0, 1.0, 0.75, 1.0 at the same seeds).
maze: &maze
  algo: RecurrentPPO
  policy: CnnLstmPolicy
  n_steps: 128
  minibatch: &chunks {sequences: chunks, length: 32, count: 4}
  n_epochs: 4
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.99
  ent_coef: 0.01
  entropy_floor: 0.5
  vf_coef: 0.5
  policy_kwargs: &compact
    features_extractor_class: tolman.agents.learners.networks:CompactCNN
    features_extractor_kwargs: {features_dim: 128, convs: [[16, 5, 2], [32, 3, 2]]}
    lstm_hidden_size: 128
    # A critic LSTM of its own: sb3-contrib's shared_lstm detaches the value head from the LSTM (and the CNN), which
    # left a linear critic on frozen-for-it features and stalled learning on RoomSeen.
    shared_lstm: false
    enable_critic_lstm: true
    net_arch: []
  n_envs: 8
  # Half the paper's 114x64 frame: rendering and the conv stack cost a quarter; a goal cake 6 m away is still
  # ~2 px tall.
  env_kwargs: {obs_width: 57, obs_height: 32}
  eval: {episodes: 12, deterministic: false}
  rnd: {coef: 0.5}
  action_prior: [0.7, 0.15, 0.15]
  prior_kl: 0.03

# Rooms. Measured on RoomSeen (docs/training.md, "Learning per step" and "Re-tuning the default"):
# * minibatch (see the header). With sb3-contrib's contiguous batches of 128 or 256 (lr 2.5e-4 or 3e-4, entropy
#   0.01-0.05, with or without reward normalisation or a separate critic CNN) the policy collapsed within 30-50k
#   steps to touching nothing (success 0); shuffled 32-step chunks in 4 minibatches do not.
# * lr 5e-4 and entropy 0.03 (3 seeds: held-out success at 150k 0.47 / 0.45 / 0.35, against lr 2.5e-4 and
#   entropy 0.01's 0.28 / 0.20 / 0.30). lr 5e-4 with entropy 0.01 collapsed (entropy fell to 0.3 of ln 3 = 1.1,
#   success 0); entropy 0.03 at lr 2.5e-4 learned no faster, and one of its 3 seeds collapsed.
# * gamma 0.99, gae_lambda 0.95 (SB3's Atari settings) with one 64-unit layer per head.
#   The paper's optimiser settings (lr 7e-5, gamma 1.0, entropy 0.1) did not collapse but had not learned by 100k.
room: &room
  algo: RecurrentPPO
  policy: MultiInputLstmPolicy
  # 64-step rollouts (512 steps of 8 envs), half the maze's (candidate K-room-auxr-n64, results/tuning-maze/README.md,
  # "Shorter rollouts"): twice the policy updates per env step, at the same 4 epochs of 4 minibatches of 32-step
  # chunks. Why: the rooms' training success tracks their held-out success, so they are limited by learning speed,
  # not by the unseen walls; at 128 steps 150k env steps are only ~2,300 gradient steps. Four seeds (sparse 3,
  # sparse 0, dense 0, dense 3) at 150k: held-out success 0.70 / 0.725 / 0.40 / 0.525 against 128 steps' 0.40 / 0.35
  # / 0.425 / 0.475, and goal_use 0.79-0.95 at all four, against +0.02 to +0.20: the first room recipe whose
  # policies use their goal by 150k. Cost, idle, end to end: 343.0 against 398.1 steps/s (0.86x;
  # results/bench_train_room_n64.csv).
  n_steps: 64
  minibatch: *chunks
  # Eight epochs per rollout (candidate K-room-auxr-e8, results/tuning-maze/README.md, "K-room-auxr-e8 at ten
  # seeds"): the gradient steps per env step of 32-step rollouts, which lifted Only Dense but collapsed an Only
  # Sparse seed, on 64-step rollouts' 4-chunk minibatches; the replayed outcome task, one step per epoch, gets eight
  # too. Ten seeds per schedule at 150k: held-out IQM 0.733 (Only Dense) and 0.675 (Only Sparse) against
  # four epochs' 0.512 and 0.617, no collapse. Cost: 13 min per trial against 9 on one core in the sweeps; idle, end
  # to end 350.9 against 552.4 steps/s (0.64x; results/bench_train_room_e8.csv).
  n_epochs: 8
  learning_rate: 5.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.03
  vf_coef: 0.5
  policy_kwargs:
    <<: *compact
    features_extractor_kwargs: {features_dim: 128, convs: [[16, 5, 2], [32, 3, 2], [32, 3, 2]]}
    net_arch: [64]
  n_envs: 8
  eval: {episodes: 40, deterministic: false}
  # RND (schedule rnd), docs/training.md "RND on the rooms": coef 5 and 0.5 without the terminal bootstrap (recipes.py)
  # collapsed to touching nothing (held-out success 0-0.075, 2 seeds each); 0.5 with it: 0.325 / 0.325.
  rnd: {coef: 0.5}
  # The maze's exploration settings, re-checked on RoomSeen (results/tuning-maze/README.md, "The rooms", candidate
  # K-room, 4 laptop seeds at 150k): the forward action_prior and prior_kl 0.03. Held-out (RoomUnseen) success
  # 0.625 / 0.325 / 0.425 / 0.45 at sparse 3 / sparse 0 / dense 0 / dense 3, against this section's 0.0 (collapsed to
  # touching nothing) / 0.475 / 0.325 / 0.325 without them. The rooms have the maze's Discrete(3).
  action_prior: [0.7, 0.15, 0.15]
  prior_kl: 0.03
  # The auxiliary outcome task, replayed (candidate K-room-auxr; tolman.agents.learners.outcome_aux): a linear head on
  # the CNN's features learns whether a step's episode ends within 4 steps at the target, at the other object, or
  # not, on 128 of the last 4,096 ending steps and 128 of the last 4,096 others per gradient step. Why: without it
  # the room critic is goal-blind (V before a target touch = V before a wrong one; tolman probe goal-use's value
  # columns), so no policy gradient teaches goal use, and the policies plateau at touching either object. With it
  # the critic reads the goal from ~120k (value gap 6-10) and the policies use it by 300k. Same four seeds (dense 0,
  # dense 3, sparse 0, sparse 3; results/tuning-maze/README.md, "Four seeds per arm at 300k"): held-out success at 300k
  # 0.85 / 0.95 / 0.75 / 0.725 against the previous section's 0.60 / 0.475 / 0.45 / 0.425, goal_use 0.95-0.99 at
  # all four against 0.87 at one; at 240k (the paper's 1M frames is 250k) 0.575 / 0.775 / 0.55 / 0.70 against
  # 0.425 / 0.575 / 0.50 / 0.55. At 150k it is no different (0.425 / 0.475 / 0.35 / 0.40 against 0.425 / 0.45 /
  # 0.325 / 0.625). Cost on RoomSeen, end to end: 0.87x and 0.97x in two idle runs (bench_train_outcome_aux.csv, _room_default.csv).
  outcome_aux: {coef: 1.0, horizon: 4, replay: 4096, batch: 256}

# Any Gymnasium env without a tolman spec whose observations are a flat Box (recipes.py: the `vector` section),
# trained with --potential (tolman.wrappers.RewardSchedule): LunarLander-v3, Testbed/MiniGrid-v0, CartPole-v1.
# SB3's feed-forward PPO with two 64-unit layers, after RL Zoo's LunarLander PPO (gae_lambda 0.98, 4 epochs,
# entropy 0.01) at this file's 8 envs; gamma 0.99 is also the shaping's. In-process envs: an MLP env step costs
# microseconds, less than a worker round trip. Not tuned (docs/training.md, "Any Gymnasium env").
vector:
  algo: PPO
  policy: MlpPolicy
  n_steps: 256
  batch_size: 256
  n_epochs: 4
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.98
  ent_coef: 0.01
  vf_coef: 0.5
  policy_kwargs: {net_arch: [64, 64]}
  n_envs: 8
  eval: {episodes: 20, deterministic: false}
  vec_env: {kind: dummy}

# Fallback for a family this file does not know (e.g. a user maze registered with its own family): the maze
# settings, which fit any image-observation TolmanEnv.
"*":
  <<: *maze
  action_prior: null  # a maze of one's own may have other actions: its untrained policy starts uniform
  prior_kl: null  # against a uniform prior the pull is a two-sided entropy bonus, which starved the cross maze
