# Only pairs that can touch within the next dt get an edge: a free body costs nothing.
kind: contact            # full | radius | contact
radius_cutoff: 2.0       # m, for kind=radius
contact_margin: 0.1      # m, slack on the swept-disk test
contact_chain: false     # true: a second pass adds pairs a first-pass impulse could bring into contact
features: invariant      # invariant | paper
