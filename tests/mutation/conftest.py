"""The mutation check is a tool, not a test: pytest collects nothing here (see run.py)."""

collect_ignore_glob = ["*.py"]
