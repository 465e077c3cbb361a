# E: candidate A (gae_lambda 0.99) with ent_coef 0.001 instead of 0.005: in a starved run the entropy bonus is the only consistent gradient, and it pulls a forward-biased policy (which explores faster) back to uniform (D sparse s2: forward 0.54 at 26k, success 0.75; 0.38 at 151k, success 0.5-0)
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
