# Static assignment of a network (env=network): the m supervisors on the riskiest agents,
# Human there (controls action, effort; or the oracle's with policy.oracle=<solve folder>)
_target_: oversight_rl.dgm.index.static
oracle: null
action: 0.5
effort: 0.5
quadrature: 3
