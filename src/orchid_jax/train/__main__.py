"""``python -m orchid_jax.train``: the training command line (:func:`orchid_jax.cli.train.main`)."""

from orchid_jax.cli.train import main

main()
