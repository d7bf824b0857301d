# The baseline of paper 000 (its ref. [17], Pfeiffer et al. 2017) at its own size (~4.2 M parameters): 720-bin
# scan + raw target, trained on the same data with the same loss and optimiser as configs/il/paper.yaml.
dataset: out/datasets/il
dataset_split: train
model:
  kind: pfeiffer
  size: paper
target_source: gt
lr: 0.001
batch_size: 64
epochs: 40
seed: 0
val_fraction: 0.2
patience: 5
checkpoint_dir: out/il/pfeiffer
threads: 2
