"""Pictures of runs: robots rendered with MuJoCo (``render``; public as
:mod:`orchid_jax.render`) and training curves (``plots``)."""
