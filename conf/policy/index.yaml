# Index policy of a network (env=network): python -m oversight_rl.evaluate env=network
# policy=index policy.oracle=outputs/reports/oracle [policy.threshold=0.5]; the oracle's human
# cost sets the price lambda (docs/model.md section 11.6)
_target_: oversight_rl.dgm.index.index
oracle: null
threshold: 0.0
quadrature: 3
