# Greedy policy of a solved benchmark: python -m oversight_rl.evaluate policy=dgm policy.run_dir=outputs/solve/oracle/<run>
_target_: oversight_rl.dgm.checkpoint.load_policy
run_dir: ???
quadrature: 3
