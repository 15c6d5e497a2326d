"""Analysis of an estimator: the design-gradient check against finite differences."""
