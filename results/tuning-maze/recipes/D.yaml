# D: candidate A (gae_lambda 0.99) with 16 envs per rollout instead of 8: more independent exploration, so fewer rollouts hold no reward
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
  ent_coef: 0.005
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
  n_envs: 16
  env_kwargs:
    obs_width: 57
    obs_height: 32
  eval:
    episodes: 12
    deterministic: false
  rnd:
    coef: 0.5
