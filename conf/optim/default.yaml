lr: 1.0e-3
weight_decay: 0.0
scheduler: cosine        # cosine | none
min_lr_ratio: 0.02       # the cosine schedule ends at lr × this, not at 0: the last epochs still take steps
