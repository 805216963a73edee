# The paper-scale test split (conf/data/paper.yaml): 10,000 free-space scenes of 2-5 disks, pymunk
# corrected at 100 substeps. Each split has its own seed stream, so these are the same 10,000 test
# scenes as data=paper's whatever n_train says; n_train and n_val are cut so only the test split costs time.
name: paper_test
box: null
box_share: 1.0
pileup_share: 0.0
n_train: 1
n_val: 1
n_test: 10000
