description: "tuning-maze candidate J (H + action_floor 0.1: a uniform share of 0.1 mixed into the policy): CrossMaze goal 2 held out, 250k; first the seeds where H ended on one arm (sparse 2, dense 4, dense 0), then two it learned (sparse 0, dense 3)"
wall_time: "about 20 min per trial on one core; 5 trials"
recipe: recipes/J.yaml
cpus_per_trial: 1
grid:
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [sparse]
    seeds: [2]
    steps: 250k
    train: {eval_every: 25k}
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [dense]
    seeds: [4]
    steps: 250k
    train: {eval_every: 25k}
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [dense]
    seeds: [0]
    steps: 250k
    train: {eval_every: 25k}
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [sparse]
    seeds: [0]
    steps: 250k
    train: {eval_every: 25k}
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [dense]
    seeds: [3]
    steps: 250k
    train: {eval_every: 25k}
