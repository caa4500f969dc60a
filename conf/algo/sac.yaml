# SAC without filters (docs/model.md section 7.3): SAC with the 40 filter inputs held at zero
defaults:
  - /schema/algo/sac@_here_
  - _self_

name: sac
label: SAC
filters: false
