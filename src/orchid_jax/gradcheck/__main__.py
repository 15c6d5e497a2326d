"""``python -m orchid_jax.gradcheck``: the design-gradient check's command line
(:func:`orchid_jax.cli.gradcheck.main`)."""

from orchid_jax.cli.gradcheck import main

main()
