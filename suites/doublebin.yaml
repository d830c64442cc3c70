# The default `make run` suite (7.8 minutes measured on the 2-core CPU machine: the two trials in
# parallel, one torch thread each; 13.3 min with one worker, 9.7 min with one worker and two
# threads, which contention makes far slower on a shared machine): HACMan++ and
# the P-DQN baseline train on MuJoCo for a short budget, then they and the scripted oracle and the
# random policy are scored on DoubleBin (5 cm cube, se2 goals). The budget shows the pipeline end
# to end; it is far too small for the agents to learn the task (see suites/learning-doublebin.yaml).
name: doublebin
description: DoubleBin (cube, se2 goals) on MuJoCo; short HACMan++ and P-DQN training, oracle, random
task: DoubleBin-v0
task_options: {object: cube5, goal_mode: se2, episode_length: 10}
observation: {camera_size: 128, n_object_points: 100, n_background_points: 300}
backends: [mujoco]
policies: [hacman_pp, pdqn, scripted, random]
episodes: 30
seed: 0
train:
  backend: mujoco
  steps: 1500
  random_steps: 300
  updates_per_step: 1.0
  eval_every: 500
  eval_episodes: 10
  checkpoint_every: 500
  seeds: [0]
  torch_threads: 1
  workers: 2
