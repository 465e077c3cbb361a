# K-room-vf: K-room with a critic CNN of its own (policy_kwargs share_features_extractor: false).
# Why: on K-room's and K-room-more's finals the critic does not tell a coming target touch from a coming wrong one:
# V one step before the touch is 4.87 vs 4.96 (K-room sparse 3), 4.35 vs 4.40 (sparse 1), 4.77 vs 4.76 (sparse 2):
# the goal-blind 0.5 * 10 + 0.5 * (-1) = 4.5 (/work/tune/discrim/critic.py, 100 episodes each). The same CNN
# trained supervised on frames of a scripted approach tells target from wrong object with 0.99 accuracy within 2 m
# and 0.95 at 2-3 m in 4 epochs of 29k frames (results/tuning-maze/README.md, "The critic is goal-blind"). So the
# features can carry it; the shared CNN, trained by the policy loss and half-weighted value loss, does not. A
# critic CNN of its own is trained by the value regression alone.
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
    share_features_extractor: false
    lstm_hidden_size: 128
    shared_lstm: false
    enable_critic_lstm: true
    net_arch: [64]
  n_envs: 8
  eval: {episodes: 40, deterministic: false}
  rnd: {coef: 0.5}
  action_prior: [0.7, 0.15, 0.15]
  prior_kl: 0.03
