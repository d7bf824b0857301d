# The paper-faithful schedule as far as paper 003 gives it (§4.2-4.3) and its authors' reference code fills in:
# actor / critics 800 -> 600, one env, one gradient step per env step on average (the reference trains after each
# episode for as many iterations as the episode had steps; SB3 spreads them over the steps), batch 40, policy delay 2,
# delayed reward window 10, Gaussian exploration noise 1.0 -> 0.1 over 500k steps, 500-step episodes, 7,800
# episodes (~2-3 M steps). NOT run to the end here: measured 112 ms per gradient step (800/600, batch 256) on the
# loaded 2-core VM, i.e. days for 2 M updates; it is here to be run on a real machine.
run_dir: out/td3/paper_s0
seed: 0
task:
  world_kinds: [cluttered]
  world_seed: 190000000
  pool_size: 200
  range_noise: 0.03
  max_steps: 500
realism: true
n_envs: 1
net_arch: [800, 600]
learning_rate: 0.001
batch_size: 40
buffer_size: 1000000
gamma: 0.99
tau: 0.005
policy_delay: 2
train_freq: 1
gradient_steps: 1
learning_starts: 10000
noise_start: 1.0
noise_end: 0.1
noise_decay_steps: 500000
delayed_reward_window: 10
total_steps: 3000000
log_every: 10000
val_every: 50000
val_episodes: 100
val_world_seed: 191000000
val_pool_size: 50
checkpoint_every: 100000
tensorboard: false  # true needs the tensorboard package (not in the rl extra)
threads: 1
