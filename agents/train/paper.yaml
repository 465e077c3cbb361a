# The paper's recipe (Park et al., arXiv:2501.17842), for comparison runs and speed baselines.
#
# Mazes: the paper's public Minecraft code trains sb3-contrib RecurrentPPO "CnnLstmPolicy" with SB3's default
# NatureCNN (512 features, LSTM 256, separate actor and critic LSTMs), n_steps=512, ent_coef=0.005,
# gae_lambda=0.99; appendix A, table "hyper3", column Minecraft: learning rate 3e-4, value coefficient 0.5,
# gamma 0.99, batch 128. Everything else is the sb3-contrib default (n_epochs=10, clip 0.2).
#
# Rooms: the paper trains A3C (table "hyper3", column ViZDoom-S&U: learning rate 7e-5, value coefficient 0.5,
# gamma 1.0, entropy 0.1, 50-step episodes). We keep RecurrentPPO with MultiInputLstmPolicy for the Dict
# observation and take the table's values; the PPO-only settings (n_steps, batch, gae_lambda) follow the
# maze column, as A3C has no counterpart.

# Sections are env families (each MazeSpec's `family`): `maze` = CrossMaze and Playroom, `room` = the rooms.
# A section named by an env id would take precedence over its family's; `"*"` is the fallback for any other family.
maze: &maze
  algo: RecurrentPPO
  policy: CnnLstmPolicy
  n_steps: 512
  batch_size: 128
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.99
  ent_coef: 0.005
  vf_coef: 0.5
  env_kwargs: {obs_width: 114, obs_height: 64}
  eval: {episodes: 12, deterministic: false}
  rnd: {coef: 0.5}

room: &room
  algo: RecurrentPPO
  policy: MultiInputLstmPolicy
  n_steps: 512
  batch_size: 128
  learning_rate: 7.0e-5
  gamma: 1.0
  gae_lambda: 0.99
  ent_coef: 0.1
  vf_coef: 0.5
  eval: {episodes: 40, deterministic: false}
  # RND (schedule rnd), docs/training.md "RND on the rooms", measured with the default recipe: coef 5 and 0.5 without the
  # terminal bootstrap (recipes.py) collapsed to touching nothing (held-out success 0-0.075, 2 seeds each); 0.5
  # with it: 0.325 / 0.325. The paper's ViZDoom baseline is NGU, which tolman does not have.
  rnd: {coef: 0.5}

# Fallback for a family this file does not know (e.g. a user maze registered with its own family): the maze
# settings, which fit any image-observation TolmanEnv.
"*":
  <<: *maze
