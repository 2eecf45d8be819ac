"""Fluid velocity at a particle and the drag law, eq (10).

The fluid velocity U lives at the layer centres y_j = y_b + (j + 1/2) dy; it
is 0 at the bed top y_b, linear between nodes and constant above the top
centre (tau_f = 0 at the surface).  ``warpflow.fluid`` uses the same
interpolation (and its adjoint for the reaction on the fluid).
"""

import warp as wp

#: C_D laws; "none" switches the drag off (no force on the grains, no reaction on the fluid)
DRAG_LAWS = ("constant", "dallavalle", "dallavalle_linear", "schiller_naumann", "none")


def make_drag_funcs(scalar, drag_law: str):
    """Interpolation and drag-law ``wp.func`` s for one precision and law.

    Args:
        scalar: ``wp.float64`` or ``wp.float32``.
        drag_law: one of :data:`DRAG_LAWS`.

    Returns:
        (profile_at, drag_factor): ``profile_at(values, y, bed_top, dy, wall)``
        interpolates a layer profile, ``drag_factor(speed, coefficient,
        viscosity, diameter)`` returns C_D(Re) |w| [m/s] (0 for "none").
    """
    if drag_law not in DRAG_LAWS:
        raise ValueError(f"drag_law = {drag_law!r}: must be one of {DRAG_LAWS}")

    @wp.func
    def profile_at(values: wp.array(dtype=scalar), y: scalar, bed_top: scalar, dy: scalar, wall: scalar):
        """Layer profile at height y; ``wall`` is the value at y <= y_b."""
        height = y - bed_top
        count = values.shape[0]
        result = wall
        if height > scalar(0.0):
            s = height / dy - scalar(0.5)
            if s < scalar(0.0):
                t = height / (scalar(0.5) * dy)
                result = wall + (values[0] - wall) * t
            else:
                j = int(wp.floor(s))
                if j >= count - 1:
                    result = values[count - 1]
                else:
                    t = s - scalar(float(j))
                    result = values[j] + (values[j + 1] - values[j]) * t
        return result

    @wp.func
    def drag_factor(speed: scalar, coefficient: scalar, viscosity: scalar, diameter: scalar):
        """C_D(Re) |w| [m/s], finite as |w| -> 0 (Re = |w| d / nu)."""
        if wp.static(drag_law == "constant"):
            return coefficient * speed
        elif wp.static(drag_law == "none"):
            return scalar(0.0)
        elif wp.static(drag_law == "dallavalle"):
            # C_D = (0.63 + 4.8 / sqrt(Re))^2  (Dallavalle 1948)
            root = scalar(0.63) * wp.sqrt(speed) + scalar(4.8) * wp.sqrt(viscosity / diameter)
            return root * root
        elif wp.static(drag_law == "dallavalle_linear"):
            # C_D = 0.44 + 24.4 / Re  (the form YADE's HydroForceEngine, Maurin et al. 2015's code, calls Dallavalle's)
            return scalar(0.44) * speed + scalar(24.4) * viscosity / diameter
        else:
            # C_D = max(24/Re (1 + 0.15 Re^0.687), 0.44)  (Schiller & Naumann 1933, continuous at Re ~ 985)
            reynolds = speed * diameter / viscosity
            turbulent = scalar(0.44) * speed
            if reynolds < scalar(1000.0):
                laminar = scalar(24.0) * viscosity / diameter * (scalar(1.0) + scalar(0.15) * wp.pow(reynolds, scalar(0.687)))
                if laminar > turbulent:
                    return laminar
            return turbulent

    return profile_at, drag_factor
