# Encoder -> layers x message passing (width hidden) -> decoder (DESIGN §4).
hidden: 128
layers: 3
heads: 8
attention: true          # false: plain MessagePassing of the same width (ablation)
decoder: impulse         # impulse (momentum-conserving by construction) | node (paper's Δv)
prior: true              # the frame solver (every contact of the frame, chains included, paper eq. 4) is the prior; the network learns the rest; false: no prior (ablation_noprior)
residual: true           # false: the prior alone, no network runs (needs prior: true)

impulse_scale: global     # units of the pair decoders' outputs: global (the fitted RMS speed) | pair (each pair's |dv|: dimensionless coefficients, see model/decoders.py)
impulse_form: linear      # how the impulse decoder parametrises J: linear (J = m_r s (a n + b tan)) | polar (no prior: the pair's relative velocity after the frame has the linear form's direction and a learned length ratio; energy exact at ratio 1)
