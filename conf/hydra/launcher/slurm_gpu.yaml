# Example Slurm launcher (Hydra's submitit plugin): one Slurm job per sweep point, DDP inside it.
#   python -m pignn.train -m hydra/launcher=slurm_gpu +experiment=paper \
#     trainer.accelerator=gpu trainer.devices=4 trainer.strategy=ddp seed=0,1,2
# tasks_per_node MUST equal trainer.devices (and nodes trainer.num_nodes): srun starts one task per
# GPU, Lightning reads SLURM_* and starts no processes of its own. Edit partition/account/time for
# your cluster, or override on the command line: hydra.launcher.partition=a100 hydra.launcher.timeout_min=240
# Plain `hydra/launcher=submitit_slurm` (Hydra's defaults: 1 task, no GPU, 60 min) works too.
defaults:
  - submitit_slurm
  - _self_

partition: gpu            # your cluster's GPU partition
account: null
nodes: 1                  # = trainer.num_nodes
gpus_per_node: 4          # = trainer.devices
tasks_per_node: 4         # = trainer.devices: one DDP rank per task
cpus_per_task: 8          # DataLoader workers + the rank itself
mem_gb: 64                # per node
timeout_min: 720          # Slurm time limit (12 h)
max_num_timeout: 0        # resubmissions on timeout; resume needs ckpt_path=.../checkpoints/last.ckpt
array_parallelism: 16     # sweep jobs queued at once
setup: []                 # shell lines run before srun, e.g. ["module load cuda", "source .venv/bin/activate"]
