"""The shared training machinery: collection, loop, checkpoints, loggers and the train schemas.

``oversight_rl.training.loop.Trainer`` runs any learner of ``oversight_rl.algorithms``;
``oversight_rl.training.checkpoint.load_policy`` re-loads a trained policy for evaluation.
"""
