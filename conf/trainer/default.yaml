# Handed to lightning.Trainer as is.
max_epochs: 6              # the main job: 6 keep it within 8 min on 2 slow cores (its best validation epoch is tested)
accelerator: auto        # a GPU when there is one (the tests pin cpu); cpu | gpu to choose
devices: 1
gradient_clip_val: 1.0   # by total norm; the same norm stops the run on a non-finite gradient (module)
# torch's deterministic kernels; "warn": an op without one (possible on CUDA, none known in pignn)
# warns instead of stopping the run. On CPU it is the same as true: a resumed run matches exactly.
deterministic: warn
log_every_n_steps: 10
enable_progress_bar: true
strategy: auto           # ddp for many GPUs or nodes (see docs/scale_out.md)
num_nodes: 1
