# @package _global_
# One arm of the issue-11 ablations on the learned model (no prior); the whole table is one sweep:
#   python -m pignn.train -m hydra/launcher=parallel hydra.launcher.n_jobs=2 threads=1 +experiment=learned \
#     +ablation=base,no_attention,no_physics_loss,graph_full,graph_radius,decoder_equivariant,decoder_node \
#     seed=0,1,2 trainer.max_epochs=20 hydra.sweep.dir=outputs/multirun/ablations
#   python -m pignn.evaluate sweep=outputs/multirun/ablations sweep_suites=[pileup_10]
model:
  impulse_form: linear      # the polar form is the impulse decoder's
  decoder: equivariant      # per-node dv from edge coefficients x (n, tan): momentum not exact
