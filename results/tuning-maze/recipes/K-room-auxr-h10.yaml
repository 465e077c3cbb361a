# K-room-auxr-h10: K-room-auxr with the outcome task's horizon 10 instead of 4 (outcome_aux.horizon). Why: horizon 4
# labels only the last ~1.3 m of an approach (0.33 m steps), where the object fills the view, while a room policy
# picks the object it approaches from further out. The same CNN trained supervised tells the target from the other
# object at 0.99 within 2 m and 0.93 at 2-3 m (room_discrimination.csv), so labels out to ~3.3 m (10 steps) are
# still learnable, and they teach the features the distinction where the choice is made. K-room-auxr's critic reads
# the goal from ~120k and its policies follow only from ~200k; the issue's budget is 150k.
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
  n_steps: 128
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
  outcome_aux: {coef: 1.0, horizon: 10, replay: 4096, batch: 256}
