# Only pairs that can touch within the next dt get an edge: a free body costs nothing.
kind: contact            # full | radius | contact
radius_cutoff: 2.0       # m, for kind=radius
contact_margin: 0.1      # m, slack on the swept-disk test
features: invariant      # invariant | paper
