"""A run on disk and on machines: the run directory and its atomic writes (``rundir``),
checkpoints, the command line's training run (``runner``), devices and hosts (``hosts``)."""
