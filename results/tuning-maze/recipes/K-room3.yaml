# K-room3: K-room2 with the maze's gae_lambda 0.99 too, so the room section takes every exploration setting of the
# maze's K. Why: at 150k no room run uses its goal yet (touch accuracy 0.52-0.54, results/tuning-maze/README.md,
# "Why the rooms stop near 0.5"), because the approach to an object is learned only from about 80k (training
# success 0.07-0.17 until then). A touch comes 10-45 steps after the decisions that aimed the agent at the object;
# with gamma 0.99 and lambda 0.95 a reward's weight 20 steps back is 0.94^20 = 0.29 (40 steps: 0.09), with lambda
# 0.99 it is 0.98^20 = 0.67 (0.45). The maze's candidate A measured the same change there.
# K-room2: K-room with the maze's K entropy settings too: ent_coef 0.03 -> 0.01 paid only below entropy_floor 0.5
# nats per state. Why (K-room's progress.csv): with an entropy bonus and a KL pull to the prior of the same
# weight (0.03 each) the loss's optimum is pi proportional to sqrt(prior) = [0.52, 0.24, 0.24], entropy 1.02 nats,
# and K-room's rollout entropy rose from the prior's 0.81 to 0.97-1.05 within 15-27k steps at all four seeds while
# its training episodes lengthened to 44-46 of the 50-step limit and evaluation success fell from 0.175-0.325
# (step 0) to 0.05-0.15 (15k). With the floor the pull alone sets the optimum (the prior itself) above 0.5 nats,
# and the bonus still stops the rooms' known collapse (a policy at 0.2-0.4 nats that touches nothing).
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
  gae_lambda: 0.99
  ent_coef: 0.01
  entropy_floor: 0.5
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
