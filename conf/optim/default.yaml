# The optimiser is an object spec: training/module.py builds it with hydra.utils.instantiate, so another
# torch optimiser is one override (optim.optimizer._target_=torch.optim.SGD). Its lr and weight decay are
# the two keys below, written once and read by the spec.
lr: 1.0e-3
weight_decay: 0.0
response_lr_scale: 1.0   # the contact response's parameters (the decoder) learn at lr × this; 1: one group
optimizer:
  _target_: torch.optim.AdamW
  _partial_: true          # the module hands it its parameters
  lr: ${..lr}
  weight_decay: ${..weight_decay}
scheduler: cosine        # cosine | none
min_lr_ratio: 0.02       # the cosine schedule ends at lr × this, not at 0: the last epochs still take steps
