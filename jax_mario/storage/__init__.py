"""A run's files: the run directory (``rundir``), params and checkpoints (``checkpoint``), the
checkpoints' content-addressed chunks (``chunks``) and a shipped agent, params with its config beside
them (``shipped``). No pickle anywhere."""
