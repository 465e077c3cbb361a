# K: candidate I (the default) plus prior_kl 0.03, a loss term 0.03 * KL(pi || action_prior): I's dense seed 1 saw its last goal at 124k and none in the next 126k, its policy at 0.47 nats far from the forward prior's 0.82, with nothing to pull it back; the KL's gradient is zero at the prior and grows away from it (tolman.agents.learners.prior_kl)
maze:
  algo: RecurrentPPO
  policy: CnnLstmPolicy
  n_steps: 128
  minibatch:
    sequences: chunks
    length: 32
    count: 4
  n_epochs: 4
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.99
  ent_coef: 0.01
  entropy_floor: 0.5
  vf_coef: 0.5
  policy_kwargs:
    features_extractor_class: tolman.agents.networks:CompactCNN
    features_extractor_kwargs:
      features_dim: 128
      convs:
      - - 16
        - 5
        - 2
      - - 32
        - 3
        - 2
    lstm_hidden_size: 128
    shared_lstm: false
    enable_critic_lstm: true
    net_arch: []
  n_envs: 8
  env_kwargs:
    obs_width: 57
    obs_height: 32
  eval:
    episodes: 12
    deterministic: false
  rnd:
    coef: 0.5
  action_prior: [0.7, 0.15, 0.15]
  prior_kl: 0.03
