# L = L_pred + energy * L_energy + momentum * L_momentum + collision * L_collision
energy: 0.1
momentum: 0.1
collision: 1.0
noise: 0.0               # std of input-state noise (m) added to training windows
