# L = L_pred + velocity_l1 * L_velocity_l1 + energy * L_energy + momentum * L_momentum + collision * L_collision
#     + contact * L_contact
velocity_l1: 1.0         # |v̂ − v| / v_scale, not squared: a push that does not fade with the error (training/losses.py)
energy: 0.1
momentum: 0.1
collision: 1.0
contact: 0.0             # event models: |J − J*| / (m_r √(|u|² + s²)) per contact, J* the exact engine's answer to it (training/losses.py)
response_noise: 0.0      # σ of training noise on the bounded response's (g, β) before its clamps: pushes outputs whose
                         # truth is a bound (elastic g = 1) past it, so inference keeps them exactly (model/response.py)
response_noise_band: 3.0 # that noise reaches the outputs within this many σ of a bound, or past it; null: every output
noise: 0.0               # std of input-state noise (m) added to training windows
augment: false           # turn each free-space training window by a random angle about the origin, half of them mirrored (physics/symmetry.py)
