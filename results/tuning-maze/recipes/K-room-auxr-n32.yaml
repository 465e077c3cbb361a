# K-room-auxr-n32: K-room-auxr-n64 with rollouts of 32 steps per env (n_steps 32, 256 per rollout): four times
# K-room-auxr's policy updates per env step. Why: halving the rollout (n64) made every room policy use its goal by
# 150k (goal_use IQM 0.90 / 0.89 over 10 seeds per schedule) and raised held-out success from 0.41 to 0.59 at four
# seeds; what Only Dense still lacks at 150k is touches (terminated rate 0.43-0.65), which more updates might bring
# earlier. Each minibatch is now 2 chunks of 32 steps (64 steps): noisier gradients at the same lr 5e-4.
#
# K-room-auxr-n64: K-room-auxr with rollouts of 64 steps per env (n_steps 64, 512 per rollout) instead of 128. Why:
# K-room-auxr's training success (rollout/success_rate) tracks its held-out success (0.1 at 30k, 0.2-0.35 at 90k,
# 0.2-0.54 at 150k), so the rooms are limited by learning speed, not by generalisation to unseen walls. At 150k and
# 1,024 steps per rollout the learner takes only ~2,300 gradient steps (146 rollouts x 4 epochs x 4 minibatches);
# the supervised discrimination the same CNN learns takes ~900 steps on clean labels. Halving the rollout doubles the
# policy updates per env step (same epochs, minibatches of 4 chunks of 32 steps) and halves the lag between a
# behaviour and its update. The rooms' episodes are at most 50 steps, so 64-step rollouts still hold whole episodes.
#
# K-room-auxr: K-room-aux with the outcome task replayed (replay 4096, batch 256): each gradient step of the task
# draws 128 of the last 4,096 ending steps and 128 of the last 4,096 others. Why: K-room-aux's critic told a coming
# target touch from a coming wrong one only from its last checkpoint on (value_gap 0.01 at 120k, -0.07 at 135k,
# 8.59 at 150k, sparse 3), once a rollout held 20+ touches; before that a rollout held 2-10, too few for the task.
#
# K-room-aux: K-room plus the auxiliary outcome task (outcome_aux {coef 1.0, horizon 4};
# tolman.agents.learners.outcome_aux): after each rollout a linear head on the CNN's features learns whether a step's
# episode ends within 4 steps at the target, at the other object, or not, on every such step plus as many others.
# Why: no K-room policy uses its goal by 150k and its critic is goal-blind (V before a target touch = V before a
# wrong one, 4.9 vs 5.0 at sparse 3; tolman probe goal-use, value columns), also with a critic CNN of its own
# (K-room-vf: gap -0.15 at sparse 0; held-out success 0.20 / 0.05 at sparse 0 / 3, stopped after two seeds), while
# the same CNN trained supervised tells target from wrong object at 0.99 within 2 m
# (scripts/room_discrimination.py). The touches are one step in ~25: rare in the value regression, half of this
# task's sample (UNREAL's rebalanced reward prediction).
#
# K-room: the default's room section with the maze work's exploration settings (issue 23, part 4: "whatever the maze
# work finds, re-check it on the rooms"): action_prior [0.7, 0.15, 0.15] (forward, left, right; the rooms have the
# same Discrete(3)) and prior_kl 0.03, a loss term 0.03 * KL(pi || prior). The rooms' known failure is a policy that
# touches nothing (entropy 0.2-0.4 nats, every episode at the 50-step limit: laptop Only Sparse and S2D-C3 at seed 3);
# a forward walk runs into an object, and the KL pulls a policy that stopped doing so back to that walk.
room:
  algo: RecurrentPPO
  policy: MultiInputLstmPolicy
  n_steps: 32
  minibatch: {sequences: chunks, length: 32, count: 4}
  n_epochs: 4
  learning_rate: 5.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.03
  vf_coef: 0.5
  policy_kwargs:
    features_extractor_class: tolman.agents.learners.networks:CompactCNN
    features_extractor_kwargs: {features_dim: 128, convs: [[16, 5, 2], [32, 3, 2], [32, 3, 2]]}
    lstm_hidden_size: 128
    shared_lstm: false
    enable_critic_lstm: true
    net_arch: [64]
  n_envs: 8
  eval: {episodes: 40, deterministic: false}
  rnd: {coef: 0.5}
  action_prior: [0.7, 0.15, 0.15]
  prior_kl: 0.03
  outcome_aux: {coef: 1.0, horizon: 4, replay: 4096, batch: 256}
