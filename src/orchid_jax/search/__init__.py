"""Outer design searches (CMA-ES, random search) around the trainer, and the optuna study
store their trials live in."""
