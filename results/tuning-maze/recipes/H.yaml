# H: candidate F (gae_lambda 0.99, action_prior forward 0.7) with ent_coef 0: in a rollout without reward the entropy bonus is the one consistent gradient, and Adam scales it to full learning-rate steps however small its coefficient, so it undoes the prior (F and G sparse s0: entropy 0.82 -> 1.08 = ln 3 by 100k, success 1.0 -> 0.125-0.375)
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
  ent_coef: 0.0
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
