"""Graph room: builders (full, radius, contact), features, normalisation. No pymunk, no lightning."""
