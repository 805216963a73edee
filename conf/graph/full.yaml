defaults:
  - contact
  - _self_
kind: full
