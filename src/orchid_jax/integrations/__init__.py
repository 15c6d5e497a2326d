"""Other libraries as clients of our systems: Brax (``brax``; public as :mod:`orchid_jax.brax`)."""
