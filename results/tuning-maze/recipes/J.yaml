# J: candidate H with action_floor 0.1: the policy acts from 0.9 x its softmax + 0.1 x uniform, so every action keeps p >= 0.033 in every state. H and I became near-deterministic (mean entropy 0.03 nats) and stuck: one arm in the cross maze (3 of 8 H runs), and in the playroom success 1.0 at 25k fell to 0.17 (H) and 0.33 (I) by 75-100k with goal arrivals stalled; a soft entropy bonus cannot hold a state whose top action has p > 0.99 (its gradient vanishes there), a mixture can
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
  action_floor: 0.1
