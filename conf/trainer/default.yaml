# Handed to lightning.Trainer as is.
max_epochs: 30
accelerator: cpu
devices: 1
gradient_clip_val: 1.0
deterministic: true
log_every_n_steps: 10
enable_progress_bar: true
strategy: auto           # ddp for many GPUs or nodes (see docs/scale_out.md)
num_nodes: 1
