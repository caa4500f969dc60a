"""A run's life, from its folder to its last file, shared by ``train``, ``evaluate`` and ``solve``.

``folder``: the run folder (unique, refused when it holds another run, start-up leftovers
removed, a failure after the start recorded); ``resume``: resuming a training run and the
overrides it ignores; ``stop``: Ctrl-C and SIGTERM; ``finish``: summary, table and record, the
end every command shares; ``report`` and ``train``: the training run and its final report.
"""
