# agents/default.yaml as of commit 2ac1110 (2026-12-15), before the learner-efficiency re-tuning: the baseline of results/tuning-roomseen
# tolman's CPU-efficient recipe: the same learner (sb3-contrib RecurrentPPO) made cheap per step.
#
# Why each change (measured with `tolman bench train`, see the README):
# * CompactCNN (16-32 filters, 128 features) instead of NatureCNN (32-64-64, 512): the conv stack and its dense
#   layer are most of a forward/backward pass on a CPU.
# * Actor and critic LSTMs of 128 (sb3-contrib's default: two of 256).
# * 8 envs (the CPU count is the trainer's default): a policy forward costs about the same for 2 or 8 envs, so
#   8 envs of 128 steps give the same 1024-step rollout as the paper's 2 x 512 at a fraction of the time.
# * The whole 1024-step rollout is one minibatch, for 8 epochs (the paper: batch 128, 10 epochs). sb3-contrib's
#   recurrent buffer cuts minibatches as contiguous env-major slices, so a small minibatch is one env's few
#   episodes, and advantage normalisation within it blows up their noise; on RoomSeen that collapsed learning
#   (see the rooms section). Whether the recipe learns per step as well as the paper's is what the equal-steps
#   comparison in the README checks, on the rooms; the mazes take it over from the rooms unmeasured, as their
#   10M-frame budget is beyond a CPU session.
# * torch runs one intra-op thread (the trainer's default): see TrainConfig.torch_threads.

# Sections are env families (each MazeSpec's `family`): `maze` = CrossMaze and Playroom, `room` = the rooms.
# A section named by an env id would take precedence over its family's; `"*"` is the fallback for any other family.
maze: &maze
  algo: RecurrentPPO
  policy: CnnLstmPolicy
  n_steps: 128
  batch_size: rollout
  n_epochs: 8
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.005
  vf_coef: 0.5
  policy_kwargs: &compact
    features_extractor_class: tolman.agents.networks:CompactCNN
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

# Rooms. Measured on RoomSeen, seed 0 (README, "Learning per step"):
# * batch_size: rollout (see the header). With batch 128 or 256 (lr 2.5e-4 or 3e-4, entropy 0.01-0.05, with or
#   without reward normalisation or a separate critic CNN) the policy collapsed within 30-50k steps to touching
#   nothing (success 0); with batch 512 or 1024 it did not, and plain PPO (whose minibatches are shuffled steps)
#   did not either.
# * n_epochs 8: a full-batch epoch is a single gradient step; 4 of them per rollout learned nothing by 60k.
# * lr 2.5e-4, entropy 0.01, gamma 0.99, gae_lambda 0.95 (SB3's Atari settings) with one 64-unit layer per head.
#   The paper's optimiser settings (lr 7e-5, gamma 1.0, entropy 0.1) did not collapse but had not learned by 100k.
room: &room
  algo: RecurrentPPO
  policy: MultiInputLstmPolicy
  n_steps: 128
  batch_size: rollout
  n_epochs: 8
  learning_rate: 2.5e-4
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.01
  vf_coef: 0.5
  policy_kwargs:
    <<: *compact
    features_extractor_kwargs: {features_dim: 128, convs: [[16, 5, 2], [32, 3, 2], [32, 3, 2]]}
    net_arch: [64]
  n_envs: 8
  eval: {episodes: 40, deterministic: false}
  rnd: {coef: 5.0}

# Fallback for a family this file does not know (e.g. a user maze registered with its own family): the maze
# settings, which fit any image-observation TolmanEnv.
"*":
  <<: *maze
