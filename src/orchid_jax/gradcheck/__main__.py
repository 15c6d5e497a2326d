"""``python -m orchid_jax.gradcheck``: the design-gradient check's command line
(:func:`orchid_jax.cli.train.gradcheck_main`)."""

from orchid_jax.cli.train import gradcheck_main

gradcheck_main()
