"""One DEM substep, fused: contacts with history (eqs 1-4), gravity (eqs 5-6), drag (eq 10), integration.

One thread per block of mobile particles gathers over each particle's Verlet
candidates (no scatter, no atomics on forces), reads ``src`` and writes
``dst`` (double-buffered state and history), so the result does not depend on
thread order.  Integration is semi-implicit (symplectic) Euler, first order::

    v' = v + F/m dt,   omega' = omega + T/I dt,   x' = x + v' dt

The kernel's arguments are seven structs (:func:`substep_types`) and the
position of the substep in its chunk; the stages of a particle's substep are
the ``wp.func`` s below, in the order they run.  Flags and force rows:
:mod:`warpflow.kernels.layout`.

Batched ensembles (``batched=True``, :mod:`warpflow.ensemble`): one launch
advances the particles of many independent scenes.  The blocks of particles
a thread takes never straddle two scenes (``Scenes.block_scene``,
``block_first``, ``block_last``); a thread takes its block's scene's
``Constants``, ``Fluid`` and ``Records`` structs from the ``Scenes`` arrays
in place of the launch-wide ones, once, and the particle loop is the
single-scene code unchanged.  The ensemble's
global index space puts every scene's mobile particles first (scene by
scene), then every bed (scene by scene), and each scene's ``Constants``
carries the global mobile count, so within a scene the order of indices,
the test ``j >= mobile_count`` for a bed partner and the slot layout are
those of the scene run alone: its forces sum in the same order, bit for bit.
Without ``batched`` the ``Scenes`` argument is an empty placeholder, never
read (the code that reads it is not compiled).
"""

import warp as wp

from .contact import contact_slot_type, make_contact_law
from .drag import make_drag_funcs
from .layout import (
    FLAG_REBUILD,
    FLAG_SLOTS,
    FLAG_SLOTS_PARTICLE,
    FLAG_STALE,
    FLAG_STALE_PARTICLE,
    FLAG_UNSTABLE,
    FLAG_UNSTABLE_PARTICLE,
    FLAG_UNSTABLE_STEP,
    FORCE_BED,
    FORCE_DRAG,
    FORCE_GRAVITY,
    FORCE_PARTICLES,
    WALL_PARTNER,
    make_minimum_image,
    make_slot_index,
)
from .block import make_block_chunk_kernel
from .team import make_team_chunk_kernel, shared_add, shared_min

_TYPES = {}


def substep_types(scalar):
    """The argument structs of the substep for one precision (built once per precision).

    Returns:
        dict with ``Constants`` (the model's constants: contact law, weights,
        dt, thresholds, fluid-grid constants, counts), ``Buffers`` (one state:
        positions, velocities, spins, history, contact_count, impulse),
        ``Lists`` (Verlet candidates, counts, reference positions), ``Fluid``
        (U and C at the layer centres), ``Records`` (flags, forces, sums,
        collision events), ``Slot`` (one contact's history) and ``Scenes``
        (batched ensembles: the blocks of particles, each within one scene,
        and per scene its ``Constants``, ``Fluid`` and ``Records`` and
        whether it still runs).
    """
    if scalar in _TYPES:
        return _TYPES[scalar]
    vec2 = wp.vec2d if scalar == wp.float64 else wp.vec2f
    vec3 = wp.vec3d if scalar == wp.float64 else wp.vec3f
    Slot = contact_slot_type(scalar)

    @wp.struct
    class Constants:
        length: scalar
        radius: scalar
        normal_stiffness: scalar
        tangential_stiffness: scalar
        normal_damping: scalar
        tangential_damping: scalar
        cohesion: scalar
        tan_friction: scalar
        inverse_mass: scalar
        inverse_inertia: scalar
        weight: vec2
        dry_weight: vec2
        dt: scalar
        soft_displacement_sq: scalar
        stale_displacement_sq: scalar
        max_overlap: scalar
        bed_top: scalar
        layer_height: scalar
        surface: scalar
        drag_prefactor: scalar
        drag_coefficient: scalar
        viscosity: scalar
        hindrance_exponent: scalar
        side_wall_friction: scalar
        particles_per_thread: int
        mobile_count: int
        slots: int

    @wp.struct
    class Buffers:
        positions: wp.array(dtype=vec2)
        velocities: wp.array(dtype=vec2)
        spins: wp.array(dtype=scalar)
        history: wp.array(dtype=Slot)
        contact_count: wp.array(dtype=wp.int32)
        impulse: wp.array(dtype=scalar)

    @wp.struct
    class Lists:
        candidates: wp.array(dtype=wp.int32)
        candidate_count: wp.array(dtype=wp.int32)
        reference_positions: wp.array(dtype=vec2)
        capacity: int

    @wp.struct
    class Fluid:
        velocity: wp.array(dtype=scalar)
        concentration: wp.array(dtype=scalar)
        fluctuation: wp.array(dtype=vec2)
        spanwise: wp.array(dtype=scalar)
        first_particle: int

    @wp.struct
    class Records:
        flags: wp.array(dtype=wp.int32)
        forces: wp.array2d(dtype=vec2)
        force_sums: wp.array2d(dtype=vec2)
        contact_stress_sums: wp.array(dtype=vec3)
        chunk_first_step: wp.array(dtype=wp.int64)
        event_count: wp.array(dtype=wp.int32)
        event_ints: wp.array2d(dtype=wp.int64)
        event_values: wp.array2d(dtype=scalar)
        images: wp.array(dtype=wp.int32)

    @wp.struct
    class Scenes:
        block_scene: wp.array(dtype=wp.int32)
        block_first: wp.array(dtype=wp.int32)
        block_last: wp.array(dtype=wp.int32)
        constants: wp.array(dtype=Constants)
        fluids: wp.array(dtype=Fluid)
        records: wp.array(dtype=Records)
        active: wp.array(dtype=wp.int32)

    _TYPES[scalar] = {"Constants": Constants, "Buffers": Buffers, "Lists": Lists, "Fluid": Fluid, "Records": Records, "Slot": Slot,
                      "Scenes": Scenes}
    return _TYPES[scalar]


def make_step_kernel(
    scalar,
    keep_slip_dashpot: bool = True,
    interpolated_contact_timing: bool = False,
    clamp_tensile: bool = False,
    with_fluid: bool = False,
    drag_law: str = "constant",
    hindrance: bool = False,
    dry_above_surface: bool = True,
    record_forces: bool = False,
    record_collisions: bool = False,
    check_stability: bool = True,
    slot_major: bool = False,
    flat_wall: bool = False,
    batched: bool = False,
    turbulent_fluctuations: bool = False,
    spanwise_fluctuations: bool = False,
    side_wall_friction: bool = False,
    team: bool = False,
    block_chunk: int = 0,
    cuda_max_registers: int = 0,
):
    """The fused substep kernel for one set of compile-time options.

    What a scene does not use is not compiled: without a fluid no
    interpolation and no drag; without force records nothing is stored;
    without collision records no impulses and no events; without a flat wall
    no wall contact.

    Args:
        scalar: ``wp.float64`` or ``wp.float32``.
        keep_slip_dashpot, clamp_tensile: contact [choice] options (eqs 2-3).
        interpolated_contact_timing: onset and release of a contact inside a
            step carry the impulse of the part of the step the contact lasts.
        with_fluid: drag (eq 10) from the layer profile U(y).
        drag_law: C_D law (``kernels.drag.DRAG_LAWS``); "none": no drag, no interpolation.
        hindrance: drag times (1 - C)^-n.
        dry_above_surface: above the free surface no drag and the dry weight.
        record_forces: each particle's force by source (and its sum), and its
            Love-Weber share of the particle-contact stress (xx, xy, yy).
        record_collisions: carry each contact's normal impulse and emit an
            event (step, i, j, kind, height, impulse) when the contact breaks.
        check_stability: flag non-finite states and overlaps beyond max_overlap.
        slot_major: history and candidates at k N + i (CUDA) instead of i S + k.
        flat_wall: a flat wall at y = bed_top (``bed.placement = "flat"``), in
            contact with a particle whose centre is less than r above it under
            the particle-bed law: a fixed sphere of radius r right below the
            particle, at (x_i, y_w - r), so m_eff = m and the normal is exactly
            -y; its history in a slot with partner ``WALL_PARTNER``, its force
            in the bed row.
        batched: a batched ensemble: thread ``t`` takes block
            ``t + first_block`` of the ``Scenes`` block table and its scene's
            ``Constants``, ``Fluid`` and ``Records`` (the launch-wide ones are
            not read); the particles of a scene whose ``active`` is 0 are left
            as they are.
        side_wall_friction: the grains' Coulomb friction on the side walls of a
            narrow channel: a normal load ``side_wall_friction`` (mu_w beta) times
            the sum of the grain's compressive contact normal forces, applied
            implicitly after the other forces (it stops the grain's velocity,
            never reverses it); its force goes into the bed row.
        turbulent_fluctuations: the drag's slip gains the grain's fluctuation
            ``fluid.fluctuation[i - fluid.first_particle]`` (the random walk of
            ``warpflow.fluid.fluctuations``).
        spanwise_fluctuations: the slip speed of the drag law also counts the
            spanwise fluctuation w' = ``fluid.spanwise[i - fluid.first_particle]``
            (|u_rel| of a 3D slip whose third component the plane does not
            resolve); the force stays in the plane.
        team: the chunk kernel of a CPU team member instead
            (:func:`warpflow.kernels.team.make_team_chunk_kernel`): the same
            substep, the flags and the collision-event counter updated with
            atomics that hold across CPU threads.
        block_chunk: if > 0, the chunk kernel of resident CUDA blocks of up
            to this many threads instead
            (:func:`warpflow.kernels.block.make_block_chunk_kernel`): all the
            chunk's substeps in one launch, a grid barrier between them (one
            scene or a batched ensemble; CUDA).
        cuda_max_registers: if > 0, the launch-per-substep kernel is compiled
            with at most this many registers a thread (``__maxnreg__``): more
            resident warps, the same arithmetic (CUDA; the CPU ignores it).

    Returns:
        The ``wp.kernel`` ``dem_substep(src, dst, lists, constants, fluid,
        records, scenes, first_block, step_in_chunk, steps_left, chunk_length)``
        (with ``team``: ``dem_team_chunk``, see :mod:`warpflow.kernels.team`;
        with ``block_chunk``: ``dem_block_chunk``, see :mod:`warpflow.kernels.block`).
    """
    types = substep_types(scalar)
    Constants, Buffers, Lists, Fluid, Records, Slot, Scenes = (
        types[k] for k in ("Constants", "Buffers", "Lists", "Fluid", "Records", "Slot", "Scenes"))
    vec2 = wp.vec2d if scalar == wp.float64 else wp.vec2f
    vec3 = wp.vec3d if scalar == wp.float64 else wp.vec3f
    pair_contact = make_contact_law(scalar, keep_slip_dashpot, clamp_tensile, interpolated_contact_timing)
    profile_at, drag_factor = make_drag_funcs(scalar, drag_law)
    slot_at = make_slot_index(slot_major)
    minimum_image = make_minimum_image(scalar)
    # Warp's CPU atomics are plain read-modify-writes: a team's shared counters need real ones
    add, minimum = (shared_add, shared_min) if team else (wp.atomic_add, wp.atomic_min)

    @wp.func
    def previous_contact(i: int, partner: int, old_count: int, src: Buffers, c: Constants):
        """(fresh, e_n, e_s, impulse so far) of i's contact with ``partner`` in the last step's history."""
        spring_n = scalar(0.0)
        spring_s = scalar(0.0)
        impulse = scalar(0.0)
        fresh = bool(True)
        for k in range(old_count):
            old = src.history[slot_at(i, k, c.mobile_count, c.slots)]
            if old.partner == partner:
                fresh = False
                spring_n = old.spring_n
                spring_s = old.spring_s
                if wp.static(record_collisions):
                    impulse = src.impulse[slot_at(i, k, c.mobile_count, c.slots)]
        return fresh, spring_n, spring_s, impulse

    @wp.func
    def keep_contact(i: int, partner: int, new_count: int, spring_n: scalar, spring_s: scalar, impulse: scalar,
                     force_n: scalar, dst: Buffers, c: Constants):
        """Write the contact into slot ``new_count`` of i's new history (if there is room), with its impulse."""
        if new_count < c.slots:
            record = Slot()
            record.partner = wp.int32(partner)
            record.spring_n = spring_n
            record.spring_s = spring_s
            dst.history[slot_at(i, new_count, c.mobile_count, c.slots)] = record
            if wp.static(record_collisions):
                dst.impulse[slot_at(i, new_count, c.mobile_count, c.slots)] = impulse + force_n * c.dt

    @wp.func
    def contact_forces(i: int, x_i: vec2, v_i: vec2, w_i: scalar, src: Buffers, dst: Buffers, lists: Lists, c: Constants):
        """Eqs (1)-(4) over i's candidates; writes i's new history into ``dst``.

        Returns (force from particles, force from the bed, torque, contacts
        found, worst overlap, Love-Weber stress share, sum of the compressive
        normal forces: only with ``side_wall_friction``, else 0).
        """
        contact_diameter_sq = scalar(4.0) * c.radius * c.radius
        force_particles = vec2(scalar(0.0), scalar(0.0))
        force_bed = vec2(scalar(0.0), scalar(0.0))
        torque = scalar(0.0)
        old_count = src.contact_count[i]
        new_count = int(0)
        worst_overlap = scalar(0.0)
        stress = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
        load = scalar(0.0)
        for n in range(lists.candidate_count[i]):
            j = int(lists.candidates[slot_at(i, n, c.mobile_count, lists.capacity)])
            # ordered pair (a, b) = (lower, higher index): both particles compute the same numbers
            b = wp.max(i, j)
            orientation = wp.where(i < j, scalar(1.0), scalar(-1.0))  # branch-free; times +-1 is exact
            offset = minimum_image((src.positions[j] - x_i) * orientation, c.length)
            distance_sq = wp.dot(offset, offset)
            if distance_sq < contact_diameter_sq:
                distance = wp.sqrt(distance_sq)
                # a new contact starts from the overlap it already has (e_n = k_n delta from onset)
                fresh, spring_n, spring_s, impulse = previous_contact(i, j, old_count, src, c)
                if wp.static(check_stability):
                    worst_overlap = wp.max(worst_overlap, scalar(2.0) * c.radius - distance)
                v_j = src.velocities[j]
                w_j = src.spins[j]
                lower = i < j
                force_on_b, force_s, spring_n, spring_s = pair_contact(
                    offset, distance,
                    wp.where(lower, v_i, v_j), wp.where(lower, v_j, v_i),
                    wp.where(lower, w_i, w_j), wp.where(lower, w_j, w_i),
                    c.radius, spring_n, spring_s, fresh,
                    c.normal_stiffness, c.tangential_stiffness, c.normal_damping, c.tangential_damping,
                    c.cohesion, c.tan_friction, c.dt,
                )
                if i == b:
                    force_particles += force_on_b
                elif j >= c.mobile_count:
                    force_bed -= force_on_b
                else:
                    force_particles -= force_on_b
                if wp.static(record_forces):
                    if j < c.mobile_count:
                        # Love-Weber: half of f (x) l per particle, f on i from j, l = x_j - x_i,
                        # which is -F (x) offset for both particles of the pair
                        stress -= scalar(0.5) * vec3(force_on_b[0] * offset[0], force_on_b[0] * offset[1], force_on_b[1] * offset[1])
                torque += c.radius * force_s
                force_n = wp.dot(force_on_b, offset) / distance
                if wp.static(side_wall_friction):
                    load += wp.max(force_n, scalar(0.0))
                keep_contact(i, j, new_count, spring_n, spring_s, impulse, force_n, dst, c)
                new_count += 1
        if wp.static(flat_wall):
            height = x_i[1] - c.bed_top
            if height < c.radius:
                # the wall as a fixed sphere of radius r right below: distance = height + r, normal -y
                distance = height + c.radius
                offset = vec2(scalar(0.0), -distance)
                fresh, spring_n, spring_s, impulse = previous_contact(i, WALL_PARTNER, old_count, src, c)
                if wp.static(check_stability):
                    worst_overlap = wp.max(worst_overlap, c.radius - height)
                force_on_wall, force_s, spring_n, spring_s = pair_contact(
                    offset, distance, v_i, vec2(scalar(0.0), scalar(0.0)), w_i, scalar(0.0),
                    c.radius, spring_n, spring_s, fresh,
                    c.normal_stiffness, c.tangential_stiffness, c.normal_damping, c.tangential_damping,
                    c.cohesion, c.tan_friction, c.dt,
                )
                force_bed -= force_on_wall
                torque += c.radius * force_s
                if wp.static(side_wall_friction):
                    load += wp.max(-force_on_wall[1], scalar(0.0))
                keep_contact(i, WALL_PARTNER, new_count, spring_n, spring_s, impulse, -force_on_wall[1], dst, c)
                new_count += 1
        return force_particles, force_bed, torque, new_count, worst_overlap, stress, load

    @wp.func
    def emit_collisions(i: int, x_i: vec2, old_count: int, new_count: int, src: Buffers, dst: Buffers, c: Constants, rec: Records, step_in_chunk: int):
        """One event per pair whose contact of the last step is gone (the lower index emits)."""
        for k in range(old_count):
            p = int(src.history[slot_at(i, k, c.mobile_count, c.slots)].partner)
            kept = bool(False)
            for q in range(new_count):
                if dst.history[slot_at(i, q, c.mobile_count, c.slots)].partner == p:
                    kept = True
            if not kept and i < p:
                slot = add(rec.event_count, 0, 1)
                if slot < rec.event_ints.shape[0]:
                    kind = int(0)
                    height = x_i[1]
                    if p >= c.mobile_count:
                        kind = 1  # a bed particle or the wall (WALL_PARTNER): the particle's height
                    else:
                        height = scalar(0.5) * (x_i[1] + src.positions[p][1])
                    rec.event_ints[slot, 0] = rec.chunk_first_step[0] + wp.int64(step_in_chunk)
                    rec.event_ints[slot, 1] = wp.int64(i)
                    rec.event_ints[slot, 2] = wp.int64(p)
                    rec.event_ints[slot, 3] = wp.int64(kind)
                    rec.event_values[slot, 0] = height
                    rec.event_values[slot, 1] = src.impulse[slot_at(i, k, c.mobile_count, c.slots)]

    @wp.func
    def body_forces(i: int, x_i: vec2, v_i: vec2, c: Constants, fluid: Fluid):
        """Gravity W of eqs (5)-(6) and the drag of eq (10) from U interpolated to the centre
        (plus the grain's turbulent fluctuation with ``turbulent_fluctuations``)."""
        gravity = c.weight
        drag = vec2(scalar(0.0), scalar(0.0))
        if wp.static(with_fluid):
            submerged = True
            if wp.static(dry_above_surface):
                if x_i[1] > c.surface:
                    submerged = False
                    gravity = c.dry_weight
            if wp.static(drag_law != "none"):
                if submerged:
                    fluid_u = profile_at(fluid.velocity, x_i[1], c.bed_top, c.layer_height, scalar(0.0))
                    slip = vec2(fluid_u - v_i[0], -v_i[1])
                    if wp.static(turbulent_fluctuations):
                        slip = slip + fluid.fluctuation[i - fluid.first_particle]
                    if wp.static(spanwise_fluctuations):
                        spanwise = fluid.spanwise[i - fluid.first_particle]
                        speed = wp.sqrt(wp.dot(slip, slip) + spanwise * spanwise)
                    else:
                        speed = wp.length(slip)
                    factor = c.drag_prefactor * drag_factor(speed, c.drag_coefficient, c.viscosity, scalar(2.0) * c.radius)
                    if wp.static(hindrance):
                        conc = profile_at(fluid.concentration, x_i[1], c.bed_top, c.layer_height, fluid.concentration[0])
                        factor = factor * wp.pow(scalar(1.0) - conc, -c.hindrance_exponent)
                    drag = factor * slip
        return gravity, drag

    @wp.func
    def track_motion(i: int, x_new: vec2, v_new: vec2, lists: Lists, c: Constants, rec: Records, steps_left: int, chunk_length: int):
        """Flag a rebuild when i would pass skin/2 before the next chunk ends; flag a stale list."""
        moved = minimum_image(x_new - lists.reference_positions[i], c.length)
        moved_sq = wp.dot(moved, moved)
        if moved_sq > c.soft_displacement_sq:
            reach = wp.sqrt(moved_sq) + scalar(float(steps_left + chunk_length)) * c.dt * wp.length(v_new)
            if reach * reach > c.stale_displacement_sq:
                if wp.static(team):
                    # written once: the flags' cache line is shared by the team's cores
                    if rec.flags[FLAG_REBUILD] == 0:
                        rec.flags[FLAG_REBUILD] = 1
                else:
                    rec.flags[FLAG_REBUILD] = 1
            if moved_sq > c.stale_displacement_sq and steps_left > 0:
                add(rec.flags, FLAG_STALE, 1)
                minimum(rec.flags, FLAG_STALE_PARTICLE, i)

    @wp.func
    def particle_substep(i: int, src: Buffers, dst: Buffers, lists: Lists, c: Constants, fluid: Fluid, rec: Records,
                         step_in_chunk: int, steps_left: int, chunk_length: int):
        """One substep of particle ``i``: reads ``src`` (i and its candidates), writes i's entries of ``dst`` and ``rec``."""
        x_i = src.positions[i]
        v_i = src.velocities[i]
        w_i = src.spins[i]
        old_count = src.contact_count[i]
        force_particles, force_bed, torque, new_count, worst_overlap, stress, load = contact_forces(i, x_i, v_i, w_i, src, dst, lists, c)
        if new_count > c.slots:
            add(rec.flags, FLAG_SLOTS, 1)
            minimum(rec.flags, FLAG_SLOTS_PARTICLE, i)
            new_count = c.slots
        dst.contact_count[i] = wp.int32(new_count)
        if wp.static(record_collisions):
            emit_collisions(i, x_i, old_count, new_count, src, dst, c, rec, step_in_chunk)
        gravity, drag = body_forces(i, x_i, v_i, c, fluid)
        total = force_particles + force_bed + gravity + drag
        # symplectic Euler (the velocity; x below, wrapped into [0, L))
        v_new = v_i + total * (c.inverse_mass * c.dt)
        if wp.static(side_wall_friction):
            # Coulomb friction mu_w N_w against the velocity the other forces give, capped at stopping the grain
            speed = wp.length(v_new)
            stop = c.side_wall_friction * load * c.inverse_mass * c.dt
            slowed = v_new * wp.where(speed > stop, (speed - stop) / speed, scalar(0.0))
            force_bed += (slowed - v_new) / (c.inverse_mass * c.dt)
            v_new = slowed
        if wp.static(record_forces):
            rec.forces[i, FORCE_PARTICLES] = force_particles
            rec.forces[i, FORCE_BED] = force_bed
            rec.forces[i, FORCE_DRAG] = drag
            rec.forces[i, FORCE_GRAVITY] = gravity
            rec.force_sums[i, FORCE_PARTICLES] = rec.force_sums[i, FORCE_PARTICLES] + force_particles
            rec.force_sums[i, FORCE_BED] = rec.force_sums[i, FORCE_BED] + force_bed
            rec.force_sums[i, FORCE_DRAG] = rec.force_sums[i, FORCE_DRAG] + drag
            rec.force_sums[i, FORCE_GRAVITY] = rec.force_sums[i, FORCE_GRAVITY] + gravity
            rec.contact_stress_sums[i] = rec.contact_stress_sums[i] + stress
        w_new = w_i + torque * (c.inverse_inertia * c.dt)
        x_new = x_i + v_new * c.dt
        # wrapped into [0, L); the periodic image count (one array, only thread i touches entry i)
        if x_new[0] >= c.length:
            x_new = vec2(x_new[0] - c.length, x_new[1])
            rec.images[i] = rec.images[i] + 1
        elif x_new[0] < scalar(0.0):
            x_new = vec2(x_new[0] + c.length, x_new[1])
            rec.images[i] = rec.images[i] - 1
        dst.positions[i] = x_new
        dst.velocities[i] = v_new
        dst.spins[i] = w_new
        if wp.static(check_stability):
            # one test: a NaN or inf anywhere makes the sum non-finite
            if not wp.isfinite(x_new[1] + v_new[0] + v_new[1] + w_new) or worst_overlap > c.max_overlap:
                add(rec.flags, FLAG_UNSTABLE, 1)
                minimum(rec.flags, FLAG_UNSTABLE_PARTICLE, i)
                minimum(rec.flags, FLAG_UNSTABLE_STEP, step_in_chunk)
        track_motion(i, x_new, v_new, lists, c, rec, steps_left, chunk_length)

    @wp.func
    def particles_substep(first: int, last: int, src: Buffers, dst: Buffers, lists: Lists, c: Constants, fluid: Fluid, rec: Records,
                          step_in_chunk: int, steps_left: int, chunk_length: int):
        """One substep of particles ``first .. last - 1`` (of one scene)."""
        for i in range(first, last):
            particle_substep(i, src, dst, lists, c, fluid, rec, step_in_chunk, steps_left, chunk_length)

    @wp.func
    def block_substep(block: int, src: Buffers, dst: Buffers, lists: Lists, c: Constants, fluid: Fluid, rec: Records, scenes: Scenes,
                      step_in_chunk: int, steps_left: int, chunk_length: int):
        """One substep of the particles of ``block`` (CPU: particles_per_thread of them; CUDA: one)."""
        if wp.static(batched):
            # a block lies in one scene: its constants, fluid profile and flags replace the launch's
            scene = scenes.block_scene[block]
            first = scenes.block_first[block]
            last = scenes.block_last[block]
            if scenes.active[scene] == 0:
                last = first
            c = scenes.constants[scene]
            fluid = scenes.fluids[scene]
            rec = scenes.records[scene]
        else:
            # a thread takes a block of particles (particles_per_thread = 1 on CUDA)
            first = block * c.particles_per_thread
            last = wp.min(first + c.particles_per_thread, c.mobile_count)
        particles_substep(first, last, src, dst, lists, c, fluid, rec, step_in_chunk, steps_left, chunk_length)

    if team:
        return make_team_chunk_kernel(types, block_substep, particle_substep, batched)
    if block_chunk:
        return make_block_chunk_kernel(types, block_substep, block_chunk)

    @wp.kernel(enable_backward=False, module="unique", module_options={"optimization_level": 3},
               cuda_max_registers=cuda_max_registers or None)
    def dem_substep(
        src: Buffers,
        dst: Buffers,
        lists: Lists,
        c: Constants,
        fluid: Fluid,
        rec: Records,
        scenes: Scenes,
        first_block: int,
        step_in_chunk: int,
        steps_left: int,
        chunk_length: int,
    ):
        block_substep(wp.tid() + first_block, src, dst, lists, c, fluid, rec, scenes, step_in_chunk, steps_left, chunk_length)

    return dem_substep
