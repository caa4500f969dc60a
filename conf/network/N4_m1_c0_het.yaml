# @package env
# Network configuration N4_m1_c0_het (docs/model.md section 11.10): 4 agents, one supervisor, no coupling, agent 3 at excitation 1.5.
agents: 4
supervisors: 1
coupling: 0.0
graph: complete
agent_scales:
  excitation_scale: [1, 1, 1, 1.5]
