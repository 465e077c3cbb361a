# F: candidate E (gae_lambda 0.99, ent_coef 0.001) with action_prior [0.7, 0.15, 0.15]: the untrained policy goes forward with probability 0.7 instead of 1/3; such a walk reaches a trained goal within 5,000 steps in 0.83 of episodes, a uniform walk in 0.29 (24 episodes each), so a reward-starved run sees several times the arrivals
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
  ent_coef: 0.001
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
