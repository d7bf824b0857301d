# wide.yaml with a larger goal reward r_g = 300 (see task.r_goal).
# TD3 (paper 003) on the 2-core CPU budget: small paper-shaped networks, 32 envs, one gradient step per vector
# step (1 per 32 env steps). Realism layer on (p3dx preset), 0.03 m range noise, 500-step episodes, delayed reward
# window 10. World pool: 200 cluttered 10 x 10 m worlds (training seeds 190,000,000 + i); validation 50 others.
run_dir: out/td3/goal300_s0
seed: 0
task:
  world_kinds: [cluttered]
  world_seed: 190000000
  pool_size: 200
  range_noise: 0.03
  max_steps: 500
  r_goal: 300.0  # eq. 4 r_g; paper 003 gives no value. 100 (the default) makes cruising (0.5 per step, bootstrapped at
  # timeouts: 0.5 / (1 - gamma) = 50) worth about as much as a goal 100 steps away (100 * 0.99^100 = 37 + the way)
realism: true
n_envs: 32
net_arch: [256, 256]
learning_rate: 0.001
batch_size: 256
buffer_size: 500000
gamma: 0.99
tau: 0.005
policy_delay: 2
train_freq: 1
gradient_steps: 1
learning_starts: 10000
noise_start: 0.5
noise_end: 0.1
noise_decay_steps: 500000
delayed_reward_window: 10
total_steps: 3000000
log_every: 10000
val_every: 25000
val_episodes: 100
val_world_seed: 191000000
val_pool_size: 50
checkpoint_every: 200000
tensorboard: false
threads: 1
