"""``python -m orchid_jax.train``: the training command line (:func:`orchid_jax.cli.main`)."""

from orchid_jax.cli import main

main()
