# Encoder -> layers x message passing (width hidden) -> decoder (DESIGN §4).
hidden: 128
layers: 3
heads: 8
attention: true          # false: plain MessagePassing of the same width (ablation)
decoder: impulse         # impulse (momentum-conserving by construction) | node (paper's Δv)
prior: true              # false: no prior (ablation_noprior); the impulse starts from paper eq. 4 at the predicted contact; the network learns the rest

