# Hydra configuration of oversight_rl (shipped as the package oversight_rl.conf).
