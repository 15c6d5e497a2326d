"""Learning: the controller and critic networks, the rollout and losses of each
design-gradient estimator (``objective``), and the trainer (``trainer``: ``TrainConfig``,
``make_train``; public as :mod:`orchid_jax.train`)."""
