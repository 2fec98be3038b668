"""Contact surfaces (charts with Montana's forms), their compiled kernels, closest points
between placed surfaces, and the one constructor of a surface from a MuJoCo geom.

* :mod:`reorient.model.surfaces.kernels`: kind codes, packed parameters and the compiled
  kernels CONNECT's loop calls;
* :mod:`reorient.model.surfaces.charts`: the :class:`Surface` base and the surfaces;
* :mod:`reorient.model.surfaces.closest`: closest points of two placed surfaces (the geometric
  re-projection of a contact);
* :mod:`reorient.model.surfaces.geoms`: :func:`surface_from_geom`.

See docs/surfaces.md.
"""

from reorient.model.surfaces.charts import (
    Capsule,
    Cylinder,
    Ellipsoid,
    Plane,
    Sphere,
    Surface,
    SurfaceForms,
)
from reorient.model.surfaces.closest import (
    ClosestPoints,
    ContactSolution,
    PlacedSurface,
    closest_points,
    contact_from_guess,
    tangential_mismatch,
)
from reorient.model.surfaces.geoms import GeomSurface, surface_from_geom
from reorient.model.surfaces.kernels import (
    CAPSULE,
    CYLINDER,
    ELLIPSOID,
    N_PARAMS,
    PLANE,
    SPHERE,
    align_kernel,
    chart_rates_kernel,
    contact_newton_kernel,
    edge_kernel,
    ellipsoid_foot_kernel,
    forms_kernel,
    needs_rechart_kernel,
    project_kernel,
    tangential_mismatch_kernel,
)

__all__ = [
    "CAPSULE",
    "CYLINDER",
    "ELLIPSOID",
    "N_PARAMS",
    "PLANE",
    "SPHERE",
    "Capsule",
    "ClosestPoints",
    "ContactSolution",
    "Cylinder",
    "Ellipsoid",
    "GeomSurface",
    "PlacedSurface",
    "Plane",
    "Sphere",
    "Surface",
    "SurfaceForms",
    "align_kernel",
    "chart_rates_kernel",
    "closest_points",
    "contact_from_guess",
    "contact_newton_kernel",
    "edge_kernel",
    "ellipsoid_foot_kernel",
    "forms_kernel",
    "needs_rechart_kernel",
    "project_kernel",
    "surface_from_geom",
    "tangential_mismatch",
    "tangential_mismatch_kernel",
]
