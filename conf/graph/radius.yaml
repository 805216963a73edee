defaults:
  - contact
  - _self_
kind: radius
