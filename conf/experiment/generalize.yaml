# @package _global_
# python -m pignn.train +experiment=generalize   (train on 2-3 bodies, test on 5 to 20)
name: generalize
data:
  name: generalize
  n_bodies: [2, 3]
  test_n_bodies: [5, 8, 10, 20]
