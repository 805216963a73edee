# @package _global_
# python -m pignn.train '+experiment=[rough,ablation_gat]'   (PyG's GATConv, the design card's layer, as message passing)
name: ablation_gat
model:
  conv: gat
