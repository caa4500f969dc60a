# Hawkes-CT-DDPG-anchored (docs/model.md section 7.4): Hawkes-CT-DDPG with the batch-mean replayed advantage penalised towards zero (algo.centre=batch_mean), which removes the source loss's blind spot; chosen on development paths (outputs/reports/gaps/ct_ddpg_centre)
defaults:
  - /schema/algo/ct_ddpg@_here_
  - _self_

name: hawkes_ct_ddpg_anchored
label: Hawkes-CT-DDPG-anchored
filters: true
centre: batch_mean
penalty: 1.0
