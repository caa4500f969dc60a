# @package env
# Network configuration N8_m1_c0.0714 (docs/model.md section 11.10): 8 identical agents, one supervisor, coupling 0.0714286 on the complete graph.
agents: 8
supervisors: 1
coupling: 0.07142857142857142
graph: complete
