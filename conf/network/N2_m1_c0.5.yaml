# @package env
# Network configuration N2_m1_c0.5 (docs/model.md section 11.10): 2 identical agents, one supervisor, coupling 0.5 on the complete graph.
agents: 2
supervisors: 1
coupling: 0.5
graph: complete
