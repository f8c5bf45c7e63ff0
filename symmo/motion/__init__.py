"""The executed motion: the spline through a result's knots, sampled at a rate, with torques and limits."""
