# A network of AI agents under a team of supervisors (docs/model.md, "Networks of agents"):
# env=network env.agents=4 env.supervisors=1 env.coupling=0.1 env.graph=ring
# env.agent_scales.excitation_scale=[1,1,1,1.5]; env.agents=1 is the single-agent model.
defaults:
  - baseline
  - _self_

agents: 4
supervisors: 1
coupling: 0.0
graph: complete
