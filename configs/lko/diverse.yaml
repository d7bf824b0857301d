# Leave-kind-out (issue 26), recipe "diverse": the dagger recipe (one DAgger round per fold) in more diverse
# training worlds — every training world draws its generator parameters (sizes, widths, densities, clutter, the
# share of glass) and re-makes up to 15 % of its solids in glass and up to 15 % in a black, absorbing material
# (lidarnav/learning/diversity.py), the VLP-16's height (±5 cm) and pitch (±2°, unknown to the robot) are drawn
# per tour. The test worlds are the generators' defaults, as for every recipe. Judged on the unseen cells, paired
# with the dagger recipe.
#   lidarnav eval il-lko --config configs/lko/diverse.yaml --workers 2
name: diverse
out: out/il_lko/diverse
kinds: [corridor, office, hall, warehouse, cluttered]
folds: leave_one_out
include_all: false   # the fold "all" (every kind) is for the recipe that is chosen: it then ships
collect:
  worlds: 12          # per kind: training world seeds 21*10^6 + i
  seed: 21
  compress: true
  expert:
    mount_height_jitter: 0.05
    mount_pitch_jitter: 2.0
    surface_mix: {glass: 0.15, black: 0.15}
    world_param_ranges:
      corridor: {width: [1.4, 3.0], n_clutter: [0, 8], open_door_fraction: [0.0, 0.6]}
      office: {corridor_width: [1.4, 2.6], door_width: [0.9, 1.3], glass_fraction: [0.0, 0.5], n_furniture: [6, 24]}
      hall: {pillar_spacing: [3.0, 7.0], n_clutter: [0, 16], n_glass: [0, 6]}
      warehouse: {aisle_width: [1.8, 3.2], n_pallets: [4, 16], n_clutter: [0, 8]}
      cluttered: {density: [0.05, 0.25], low_fraction: [0.0, 0.3], circle_fraction: [0.2, 0.8]}
train:
  model: {kind: navcnn, size: compact-memory-scan, overrides: {}}
  target_source: gt
  lr: 0.001
  batch_size: 64
  epochs: 6
  patience: 2
  val_fraction: 0.1
  mirror: true
  seed: 0
  threads: 2
  torchscript: false
dagger:
  rounds: 1
  worlds: 6           # per training kind and round: world seeds (23 + r - 1)*10^6 + i, never a held-out kind
  seed: 23
  epochs: 3
  config: {beta: 0.0} # the learner drives every step (the expert takes over only at stalls / low clearance)
eval:
  episodes: 30        # per test kind; world seeds from eval seed 626 (>= 10^9), the same for every fold
  seed: 626
  localization: scan_matching
  realism: true
  classic: true
  cells: unseen
  reference: {il-cnn-scan: [corridor, office, hall]}   # the shipped model (DAgger, 564k samples) on the same episodes
