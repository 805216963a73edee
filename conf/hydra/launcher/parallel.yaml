# Parallel sweep jobs on this machine: Hydra's joblib launcher, loky worker processes.
#   python -m pignn.train -m hydra/launcher=parallel threads=1 seed=0,1,2,3
# Pass threads=1 (one torch thread per job), or threads=K with n_jobs x K <= cores: n_jobs torch
# processes each with its default thread pool oversubscribe the CPU. (loky also caps each worker's
# OMP_NUM_THREADS at cores // n_jobs, which torch follows when threads=null.)
# More jobs: hydra.launcher.n_jobs=8. Hydra's own `hydra/launcher=joblib` works as well (n_jobs=-1,
# every core). Not named joblib.yaml: that would shadow Hydra's schema of that name (deprecated).
defaults:
  - joblib
  - _self_

n_jobs: 2
backend: loky
prefer: processes
