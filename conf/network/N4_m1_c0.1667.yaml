# @package env
# Network configuration N4_m1_c0.1667 (docs/model.md section 11.10): 4 identical agents, one supervisor, coupling 0.166667 on the complete graph.
agents: 4
supervisors: 1
coupling: 0.16666666666666666
graph: complete
