"""symmo: symbolic Gauss-Newton motion optimization."""
