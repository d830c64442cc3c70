name: probeQ
task: StackCube-v0
task_options: {episode_length: 5}
observation: {camera_size: 128, n_object_points: 64, n_background_points: 192}
backends: [mujoco]
policies: [hacman_pp]
agent_options:
  hacman_pp: {lr: 0.0003, batch_size: 32, preact_l2: 0.1, reward_scale: 0.0667}
episodes: 20
seed: 0
train:
  backend: mujoco
  steps: 12000
  random_steps: 500
  updates_per_step: 1.0
  eval_every: 1000
  eval_episodes: 20
  checkpoint_every: 1000
  seeds: [0]
  torch_threads: 1
  workers: 1
  truncation: terminal
