# Encoder -> layers x message passing (width hidden) -> decoder (DESIGN §4).
hidden: 128
layers: 3
heads: 8
attention: true          # false: plain MessagePassing of the same width (ablation)
conv: transformer        # with attention: transformer (TransformerConv, edge features) | gat (GATConv, the design
                         # card's layer) | plain (the same as attention=false)
response: bounded        # kinematics=events: bounded (energy cannot rise at a contact, for any weights; model/response.py)
                         # | free (the earlier response: unbounded rebound, free tangential change)
response_friction: true  # false: the response does not see μ (an ablation)
stick_zone: 0.0          # bounded response: raw slip outputs |b| ≤ this give β = 0 exactly (the contact points leave
                         # without slip), as raw rebounds past 1 give g = 1; 0: none (model/response.py)
slip_floor: 0.0          # bounded response: β's lower bound: 0 (friction slows a contact's slip or stops it; every raw
                         # output ≤ 0 sticks exactly) | -1 (it may also reverse the slip; checkpoints from before it)
response_features: log   # bounded response: log (its inputs also as ln(a/|s|), ln μ, ln(1 + e), so products of them are
                         # sums for its MLP) | plain (without; checkpoints from before it)
decoder: impulse         # impulse (momentum-conserving by construction) | node (paper's Δv) | equivariant (per-node Δv
                         # summed over its edges in their pair frames: rotation-equivariant, momentum not conserved)
kinematics: events       # events: the impulse decoder answers each contact inside the frame solver's event loop
                         # (model/event_simulator.py: exact kinematics, learned response); frame: one impulse per
                         # edge for the whole frame, from the start-of-frame graph (the paper's layout)
prior: false             # true: the hybrid (+experiment=hybrid): the frame solver's eq. 4 answer plus a learned correction
correction: true           # hybrid only; false: its prior alone, no network runs

impulse_scale: global     # kinematics=frame: units of the pair decoders' outputs: global (the fitted RMS speed) | pair (each pair's |dv|)
impulse_form: linear      # kinematics=frame: linear (J = m_r s (a n + b tan)) | polar (learned length ratio; energy exact at ratio 1)
