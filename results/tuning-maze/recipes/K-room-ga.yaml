# K-room-ga: K-room with gated-attention goal fusion in the CNN (goal_fusion: gated; Chaplot et al. 2018, built for
# ViZDoom's go-to-the-object rooms). At 150k K-room's and K-room2's runs touch an object in 0.70-0.95 of held-out
# episodes, but the wrong one about as often as the target (wrong 0.30-0.45, target 0.33-0.63; wrong = from
# eval.csv's unshaped return, 10 s - w - 0.01 L - 0.1 (1 - s - w)): they do not tell the card from the skull. With
# concatenation the goal one-hot is 2 of the projection's 514 inputs.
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
    features_extractor_kwargs: {features_dim: 128, convs: [[16, 5, 2], [32, 3, 2], [32, 3, 2]], goal_fusion: gated}
    lstm_hidden_size: 128
    shared_lstm: false
    enable_critic_lstm: true
    net_arch: [64]
  n_envs: 8
  eval: {episodes: 40, deterministic: false}
  rnd: {coef: 0.5}
  action_prior: [0.7, 0.15, 0.15]
  prior_kl: 0.03
