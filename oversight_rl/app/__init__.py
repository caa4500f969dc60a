"""What the Hydra commands share: the ConfigStore of every group's schema and the command
decorator that puts a task function under Hydra."""
