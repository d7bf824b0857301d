# TD3 (paper 003) on the 2-core CPU budget: small paper-shaped networks, 32 envs, one gradient step per vector
# step (1 per 32 env steps). Realism layer on (p3dx preset), 0.03 m range noise, 500-step episodes, delayed reward
# window 10. World pool: 200 cluttered 10 x 10 m worlds (training seeds 190,000,000 + i); validation 50 others.
run_dir: out/td3/wide_s1
seed: 1
task:
  world_kinds: [cluttered]
  world_seed: 190000000
  pool_size: 200
  range_noise: 0.03
  max_steps: 500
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
