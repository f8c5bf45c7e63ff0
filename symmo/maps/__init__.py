"""Task maps z = phi(q) and what they are built from.

* :mod:`symmo.maps.task_map`: task maps and their composition;
* :mod:`symmo.maps.finite_difference`: the k-order clique stencils D^(k);
* :mod:`symmo.maps.geometry`: analytic workspace shapes and their signed distances;
* :mod:`symmo.maps.workspace`: RieMO's latent Euclidean workspace map.
"""
