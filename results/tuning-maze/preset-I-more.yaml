description: "candidate I (the default since aae86f1) on more CrossMaze seeds, goal 2 held out, 250k, towards the issue's 10 per schedule: dense 1, sparse 1, dense 2, sparse 3, ... (I has run dense 0, 3, 4 and sparse 0, 2 in preset-I.yaml)"
wall_time: "about 17 min per trial on one core"
recipe: recipes/I.yaml
cpus_per_trial: 1
grid:
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [dense]
    seeds: [1]
    steps: 250k
    train: {eval_every: 25k}
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [sparse]
    seeds: [1]
    steps: 250k
    train: {eval_every: 25k}
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [dense]
    seeds: [2]
    steps: 250k
    train: {eval_every: 25k}
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [sparse]
    seeds: [3]
    steps: 250k
    train: {eval_every: 25k}
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [dense]
    seeds: [5]
    steps: 250k
    train: {eval_every: 25k}
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [sparse]
    seeds: [4]
    steps: 250k
    train: {eval_every: 25k}
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [dense]
    seeds: [6]
    steps: 250k
    train: {eval_every: 25k}
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [sparse]
    seeds: [5]
    steps: 250k
    train: {eval_every: 25k}
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [dense]
    seeds: [7]
    steps: 250k
    train: {eval_every: 25k}
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [sparse]
    seeds: [6]
    steps: 250k
    train: {eval_every: 25k}
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [dense]
    seeds: [8]
    steps: 250k
    train: {eval_every: 25k}
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [sparse]
    seeds: [7]
    steps: 250k
    train: {eval_every: 25k}
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [dense]
    seeds: [9]
    steps: 250k
    train: {eval_every: 25k}
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [sparse]
    seeds: [8]
    steps: 250k
    train: {eval_every: 25k}
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [sparse]
    seeds: [9]
    steps: 250k
    train: {eval_every: 25k}
