"""The command lines. Nothing in the library imports this package."""
