"""Compiling a run's programs ahead of time and caching them: JAX's persistent XLA cache
(``xla_cache``), the serialized-program store (``program_store``), and the compiler that
uses both (``compiler``)."""
