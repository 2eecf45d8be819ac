"""The fluid residual of many scenes at once: :class:`BatchProblem`, a batched FluidProblem.

The layers, faces and (touching) particles of B scenes are concatenated scene
by scene; every elementwise operation of :mod:`warpflow.fluid.residual`,
:mod:`~warpflow.fluid.mixing`, :mod:`~warpflow.fluid.drag` and
:mod:`~warpflow.fluid.walls` runs once on the concatenated arrays with the
scenes' scalars broadcast, each scalar computed first exactly as the scalar
code computes it (Python floats, the same association), so every element is
bit-identical to the scalar code's.  Reductions keep the scalar order:
``bincount`` over per-scene bins (the deposit of the drag reaction), a
cumulative sum per row of a (B, max M) array (the stress integrals, the
initial profile, Li & Sawamoto's mixing length), ``maximum.reduceat`` for the
max norms.  Options that change a formula (mixing length, viscous stress,
side walls, fluid fraction) are masks over the scenes; the drag law and
``above_surface`` must be the same for all (the batched solve groups by them).

Layout: scene s has layers ``lay_off[s] + j`` (j < M_s), faces
``face_off[s] + f`` (f <= M_s, ``face_off[s] = lay_off[s] + s``) and touching
particles ``part_off[s] + p``.  The face above layer j, ``ext[j]``, is also
layer j's slot in the "extended" arrays of the interpolation, whose slot
``face_off[s]`` is the bed wall (U = 0).
"""

from __future__ import annotations

import math

import numpy as np

from warpflow.fluid.drag import hindrance_factor
from warpflow.fluid.interpolation import interpolation_weights
from warpflow.fluid.walls import DEAN_COEFFICIENT, yade_wall_stress

__all__ = ["BatchProblem", "drag_law_constants", "ranges"]

_WALL_CODES = {"none": 0, "laminar": 1, "smooth": 2, "yade_natural_log": 3}


def ranges(starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """The concatenation of ``arange(start, start + count)`` for each pair (int64)."""
    starts = np.asarray(starts, dtype=np.int64)
    counts = np.asarray(counts, dtype=np.int64)
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    shift = starts - (np.cumsum(counts) - counts)
    return np.arange(total, dtype=np.int64) + np.repeat(shift, counts)


def _offsets(counts: np.ndarray) -> np.ndarray:
    return (np.cumsum(counts) - counts).astype(np.int64)


def _where_index(mask: np.ndarray):
    """``None`` (no element), ``slice(None)`` (all) or the indices of ``mask``."""
    if not mask.any():
        return None
    if mask.all():
        return slice(None)
    return np.flatnonzero(mask)


class BatchProblem:
    """Everything of the residuals of B scenes that does not depend on U (build with :meth:`build`).

    Attributes:
        params: the scenes' :class:`~warpflow.fluid.params.FluidParams`.
        count: B.
        layers: each layer's index in the problem this one was taken from
            (:meth:`take`; ``arange`` for a built one).
        layer_count, particle_count: (B,) M_s and the touching particles N_s.
        lay_off, face_off, part_off: (B,) first layer / face / particle of each scene.
        lay_scene: (sum M,) the scene of each layer.
        scene_slices: scene s's layers, ``slice(lay_off[s], lay_off[s] + M_s)``.
    """

    # ------------------------------------------------------------------ construction
    @classmethod
    def build(cls, params, particle_y, particle_u, particle_v, concentration, source):
        """The problem of validated scenes (float64 arrays, as the scalar checks return them).

        All scenes must share ``drag_law`` and ``above_surface``.

        Returns:
            ``(problem, errors)``: errors maps a scene's position to the
            ``ValueError`` the scalar :class:`~warpflow.fluid.residual.FluidProblem`
            raises for it (the hindrance's concentration range); drop those
            scenes with :meth:`take`.
        """
        self, S, L, F = cls._build_layers(params, concentration, source)
        params, count, M, C = self.params, self.count, S["M"], L["C"]
        above = params[0].above_surface
        per_scene = _per_scene
        # particles: the interpolation weights on each scene's grid, then those touching the fluid
        raw = np.array([y.size for y in particle_y], dtype=np.int64)
        p_scene = np.repeat(np.arange(count), raw)
        y = np.concatenate(particle_y)
        bed = per_scene([p.bed_y for p in params])[p_scene]
        j_lo, w_lo, j_hi, w_hi = interpolation_weights(y, bed, S["dy"][p_scene], M[p_scene], above)
        touching = (w_lo + w_hi) > 0.0
        p_scene = p_scene[touching]
        S["N"] = np.bincount(p_scene, minlength=count).astype(np.int64)
        P = {"jl": j_lo[touching], "wl": w_lo[touching], "jh": j_hi[touching], "wh": w_hi[touching],
             "u": np.concatenate(particle_u)[touching], "v": np.concatenate(particle_v)[touching]}
        y, bed = y[touching], bed[touching]
        c_lo, c_wlo, c_hi, c_whi = interpolation_weights(np.maximum(y, bed), bed, S["dy"][p_scene], M[p_scene],
                                                         "submerged")
        extended = np.empty(F["f"].size)
        extended[self.ext] = C
        extended[self.face_off] = C[self.lay_off]  # the wall value of the concentration is C_0
        base = self.face_off[p_scene] + 1
        particle_c = c_wlo * extended[base + c_lo] + c_whi * extended[base + c_hi]
        hindrance, errors = _hindrance(params, p_scene, particle_c)
        denominator = per_scene([p.periodic_length * p.layer_height * p.width for p in params])[p_scene]
        P["factor"] = per_scene([p.drag_prefactor for p in params])[p_scene] * hindrance / denominator
        P["pair"] = (P["jl"] >= 0) & (P["jh"] == P["jl"] + 1)
        for name, values in zip(_LAW_CONSTANT_NAMES.get(self.law, ()), drag_law_constants(self.law, params)):
            P[name] = per_scene(values)[p_scene]
        self._set_layout(S, L, F, P, self.layers)
        return self, errors

    @classmethod
    def _build_layers(cls, params, concentration, source, coefficients: bool = True):
        """A problem with everything but its particles: ``(problem, S, L, F)``, the per-scene, per-layer and per-face
        arrays (:meth:`_set_layout` without particles done); ``coefficients=False`` leaves out the faces' K and V
        (a problem only for its drag)."""
        self = cls.__new__(cls)
        params = list(params)
        self.params = params
        self.law = params[0].drag_law
        above = params[0].above_surface
        if any(p.drag_law != self.law or p.above_surface != above for p in params):
            raise ValueError("BatchProblem: the scenes must share drag_law and above_surface")
        count = len(params)
        M = np.array([p.layer_count for p in params], dtype=np.int64)
        dy = [p.layer_height for p in params]
        S = {"M": M, "dy": np.array(dy), "half_dy": np.array([0.5 * h for h in dy])}
        S["viscous"] = np.array([p.viscous_stress for p in params], dtype=bool)
        S["wall"] = np.array([_WALL_CODES[p.side_wall_friction] for p in params], dtype=np.int64)
        lay_scene = np.repeat(np.arange(count), M)
        lay_off = _offsets(M)
        face_off = lay_off + np.arange(count)
        j = np.arange(lay_scene.size) - lay_off[lay_scene]
        C = np.concatenate(concentration)

        per_scene = _per_scene
        L = {"j": j, "C": C, "source": np.concatenate(source)}
        L["dy"] = S["dy"][lay_scene]
        L["dy2"] = per_scene([h**2 for h in dy])[lay_scene]
        L["driving"] = (per_scene([p.driving_force for p in params])[lay_scene]
                        * (1.0 - per_scene([p.driving_beta for p in params])[lay_scene] * C))
        fraction = np.array([p.fluid_fraction_in_stress for p in params], dtype=bool)
        L["wall_factor"] = (np.where(fraction[lay_scene], 1.0 - C, 1.0)
                            * per_scene([2.0 / p.width for p in params])[lay_scene])
        L["lam_slope"] = per_scene([6.0 * p.density * p.kinematic_viscosity / p.width for p in params])[lay_scene]
        factors = [0.5 * DEAN_COEFFICIENT * p.density * (p.width / p.kinematic_viscosity) ** -0.25 for p in params]
        L["smooth_factor"] = per_scene(factors)[lay_scene]
        L["smooth_slope"] = per_scene([1.75 * f for f in factors])[lay_scene]
        L["width_over_nu"] = per_scene([p.width / p.kinematic_viscosity for p in params])[lay_scene]
        L["density"] = per_scene([p.density for p in params])[lay_scene]

        face_scene = np.repeat(np.arange(count), M + 1)
        f = np.arange(face_scene.size) - face_off[face_scene]
        F = {"f": f, "eps2": per_scene([p.slope_regularisation**2 for p in params])[face_scene]}
        self._set_layout(S, L, F, None, np.arange(lay_scene.size))
        if coefficients:
            F["K"], F["V"] = self._coefficients(C, fraction)

        return self, S, L, F

    def _coefficients(self, C, fraction):
        """K_f and V_f at the faces (mixing.stress_coefficient, mixing.viscous_coefficient)."""
        params, F, lay_scene, face_scene = self.params, self.face, self.lay_scene, self.face_scene
        nonlast = self.nonlast
        c_face = np.empty(F["f"].size)
        c_face[self.face_off] = C[self.lay_off]
        c_face[self.ext[nonlast]] = 0.5 * (C[nonlast] + C[nonlast + 1])
        c_face[self.surface] = C[self.lay_off + self.layer_count - 1]

        def per_face(values):
            return np.array(values, dtype=np.float64)[face_scene]

        option = np.array([p.mixing_length for p in params])
        with np.errstate(divide="ignore", invalid="ignore"):
            l0 = np.where(c_face > 0.0, per_face([math.sqrt(p.k_f) for p in params])
                          * np.cbrt((1.0 - c_face) / np.where(c_face > 0.0, c_face, 1.0))
                          * per_face([p.diameter for p in params]), np.inf)
        cap = per_face([p.karman for p in params]) * (F["f"] * per_face([p.layer_height for p in params])
                                                      + per_face([p.effective_roughness_height for p in params]))
        for s, p in enumerate(params):
            if p.bed_mixing_length == "log_law":
                half = 0.5 * p.layer_height
                cap[self.face_off[s]] = p.karman * half / math.log1p(half / p.effective_roughness_height)
        length = np.where((option == "paper")[face_scene], np.where(c_face > 0.0, l0, cap), np.minimum(l0, cap))
        li = option == "li_sawamoto"
        if li.any():
            phi_max = np.array([p.max_volume_fraction for p in params])[lay_scene]
            deficit = (phi_max - np.minimum(C, phi_max)) / phi_max
            running = self.segment_cumsum(deficit, lay_scene, self.layer["j"])
            scale = np.array([p.karman * p.layer_height for p in params])[lay_scene]
            li_layers = li[lay_scene]
            length[self.ext[li_layers]] = (scale * running)[li_layers]
            for s in np.flatnonzero(li):
                p = params[s]
                roughness = p.effective_roughness_height
                if p.bed_mixing_length == "log_law":
                    half = 0.5 * p.layer_height
                    wall = p.karman * half / math.log1p(half / roughness)
                else:
                    wall = p.karman * roughness
                length[self.face_off[s]] = wall * deficit[self.lay_off[s]]
        phi = np.where(fraction[face_scene], 1.0 - c_face, 1.0)
        with np.errstate(over="ignore", invalid="ignore"):
            K = per_face([p.density for p in params]) * phi * length**2
        K = np.where(np.isfinite(K), K, 0.0)
        K[self.surface] = 0.0
        V = per_face([p.density * p.kinematic_viscosity for p in params]) * phi
        V[self.surface] = 0.0
        return K, V

    def _set_layout(self, S, L, F, P, layers):
        """Store the per-scene, per-layer, per-face and per-particle arrays and derive the index arrays."""
        self.scene, self.layer, self.face = S, L, F
        self.count = S["M"].size
        self.layers = layers
        M = self.layer_count = S["M"]
        self.lay_off = _offsets(M)
        self.face_off = self.lay_off + np.arange(self.count)
        self.lay_scene = np.repeat(np.arange(self.count), M)
        self.face_scene = np.repeat(np.arange(self.count), M + 1)
        self.ext = self.face_off[self.lay_scene] + L["j"] + 1
        self.scene_slices = [slice(a, a + m) for a, m in zip(self.lay_off.tolist(), M.tolist())]
        self.nonlast = np.flatnonzero(L["j"] < M[self.lay_scene] - 1)
        self.surface = self.face_off + M
        self.viscous_faces = _where_index(S["viscous"][self.face_scene])
        wall = S["wall"][self.lay_scene]
        self.wall_layers = _where_index(wall > 0)
        # the layers of each wall law: (their indices, their positions among the wall layers) or None
        self.smooth_layers, self.yade_layers = (self._among_walls(_where_index(wall == code)) for code in (2, 3))
        if P is None:
            return
        self.part = P
        N = self.particle_count = S["N"]
        self.part_off = _offsets(N)
        p_scene = np.repeat(np.arange(self.count), N)
        base = self.face_off[p_scene] + 1
        self.jlo_e, self.jhi_e = base + P["jl"], base + P["jh"]
        self.pair_index = np.flatnonzero(P["pair"])
        self.pair_layer = self.lay_off[p_scene[self.pair_index]] + P["jl"][self.pair_index]
        self.dry_layers = _where_index((N == 0)[self.lay_scene])

    def take(self, scenes) -> "BatchProblem":
        """The problem of some of the scenes (positions, increasing); itself when that is all of them."""
        scenes = np.asarray(scenes, dtype=np.int64)
        if scenes.size == self.count:
            return self
        M, N = self.layer_count[scenes], self.particle_count[scenes]
        lay = ranges(self.lay_off[scenes], M)
        face = ranges(self.face_off[scenes], M + 1)
        part = ranges(self.part_off[scenes], N)
        new = BatchProblem.__new__(BatchProblem)
        new.params = [self.params[s] for s in scenes]
        new.law = self.law
        new._set_layout({k: v[scenes] for k, v in self.scene.items()}, {k: v[lay] for k, v in self.layer.items()},
                        {k: v[face] for k, v in self.face.items()}, {k: v[part] for k, v in self.part.items()},
                        self.layers[lay])
        return new

    # ------------------------------------------------------------------ reductions in the scalar order
    def segment_cumsum(self, values, rows, cols):
        """np.cumsum of each row's values in the order of ``cols`` (row = scene): each scene's own cumsum."""
        grid = np.zeros((self.count, int(self.layer_count.max())))
        grid[rows, cols] = values
        return np.cumsum(grid, axis=1)[rows, cols]

    def integral_from_surface(self, per_volume: np.ndarray) -> np.ndarray:
        """solver._integral_from_surface of each scene, at the faces (M + 1 per scene)."""
        j = self.layer["j"]
        running = self.segment_cumsum(per_volume, self.lay_scene, self.layer_count[self.lay_scene] - 1 - j)
        out = np.zeros(self.face["f"].size)
        out[self.ext - 1] = running * self.layer["dy"]
        return out

    def segment_max(self, values: np.ndarray) -> np.ndarray:
        """np.max of each scene's layers (B,)."""
        return np.maximum.reduceat(values, self.lay_off)

    def scene_layers(self, s: int) -> slice:
        return self.scene_slices[s]

    def scene_faces(self, s: int) -> slice:
        a = int(self.face_off[s])
        return slice(a, a + int(self.layer_count[s]) + 1)

    # ------------------------------------------------------------------ the residual
    def rates(self, velocity: np.ndarray) -> np.ndarray:
        """residual.shear_rates of each scene, at the faces."""
        rates = np.zeros(self.face["f"].size)
        rates[self.face_off] = 2.0 * velocity[self.lay_off] / self.scene["dy"]
        nonlast = self.nonlast
        rates[self.ext[nonlast]] = (velocity[nonlast + 1] - velocity[nonlast]) / self.layer["dy"][nonlast]
        return rates

    def stress(self, velocity: np.ndarray):
        """FluidProblem.stress: tau_f and d tau / d S at the faces."""
        F = self.face
        rates = self.rates(velocity)
        root = np.sqrt(rates**2 + F["eps2"])
        stress = F["K"] * rates * root
        slope = F["K"] * (2.0 * rates**2 + F["eps2"]) / root
        faces = self.viscous_faces
        if faces is not None:
            viscous = F["V"][faces]
            stress[faces] = stress[faces] + viscous * rates[faces]
            slope[faces] = slope[faces] + viscous
        return stress, slope

    def _drag_speed_product(self, speed):
        """drag.drag_speed_product with each particle's scene constants."""
        P = self.part
        if self.law == "none":
            return np.zeros_like(speed), np.zeros_like(speed)
        if self.law == "constant":
            g = P["cd"] * speed
            return g, g
        if self.law == "dallavalle":
            root = np.sqrt(speed)
            base = 0.63 * root + P["stokes"]
            return base * base, 0.63 * root * base
        if self.law == "dallavalle_linear":
            return 0.44 * speed + P["stokes"], 0.44 * speed
        reynolds = speed * P["reynolds"]
        power = reynolds**0.687
        g_laminar, g_turbulent = P["stokes"] * (1.0 + 0.15 * power), 0.44 * speed
        laminar = (reynolds < 1000.0) & (g_laminar > g_turbulent)
        g = np.where(laminar, g_laminar, g_turbulent)
        s_dg = np.where(laminar, P["stokes_slope"] * power, g_turbulent)
        return g, s_dg

    def _deposit(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        size = self.face["f"].size
        total = np.bincount(self.jlo_e, lo, minlength=size) + np.bincount(self.jhi_e, hi, minlength=size)
        return total[self.ext]

    def drag(self, velocity: np.ndarray, with_jacobian: bool):
        """FluidProblem.drag: D_j and its bands (diagonal, off-diagonal per layer), +0 for a scene without particles."""
        size = velocity.size
        if self.jlo_e.size == 0:
            zero = np.zeros(size)
            return zero, (zero, zero)
        P = self.part
        extended = np.zeros(self.face["f"].size)
        extended[self.ext] = velocity
        fluid_velocity = P["wl"] * extended[self.jlo_e] + P["wh"] * extended[self.jhi_e]
        relative = fluid_velocity - P["u"]
        speed = np.hypot(relative, P["v"])
        g, s_dg = self._drag_speed_product(speed)
        force = P["factor"] * g * relative
        reaction = -self._deposit(P["wl"] * force, P["wh"] * force)
        dry = self.dry_layers
        if dry is not None:
            reaction[dry] = 0.0
        if not with_jacobian:
            return reaction, None
        moving = speed > 0.0
        if moving.all():  # the same bits as the general form below, without its two selections
            cos2 = (relative / speed) ** 2
        else:
            with np.errstate(invalid="ignore", divide="ignore"):
                cos2 = np.where(moving, (relative / np.where(moving, speed, 1.0)) ** 2, 0.0)
        dforce = P["factor"] * (g + s_dg * cos2)
        diagonal = -self._deposit(P["wl"]**2 * dforce, P["wh"]**2 * dforce)
        pair = self.pair_index
        off = -np.bincount(self.pair_layer, (P["wl"] * P["wh"] * dforce)[pair], minlength=size)
        if dry is not None:
            diagonal[dry] = 0.0
            off[dry] = 0.0
        return reaction, (diagonal, off)

    def _among_walls(self, layers):
        """``(layers, their positions in wall_layers)`` of a subset of the wall layers, or None."""
        if layers is None:
            return None
        return layers, (np.searchsorted(self.wall_layers, layers) if isinstance(self.wall_layers, np.ndarray) else layers)

    def wall_sink(self, velocity: np.ndarray):
        """FluidProblem.wall_sink on the layers of the scenes with side walls: ``(index, W, dW/dU)`` or ``None``."""
        index = self.wall_layers
        if index is None:
            return None
        L = self.layer
        u = velocity[index]
        slope = L["lam_slope"][index]
        tau = slope * u
        derivative = slope.copy()
        if self.smooth_layers is not None:
            layers, smooth = self.smooth_layers
            us = u[smooth]
            speed = np.abs(us)
            turbulent = L["smooth_factor"][layers] * speed**1.75 * np.sign(us)
            turbulent_slope = L["smooth_slope"][layers] * speed**0.75
            laminar = tau[smooth]
            use = np.abs(turbulent) > np.abs(laminar)
            tau[smooth] = np.where(use, turbulent, laminar)
            derivative[smooth] = np.where(use, turbulent_slope, derivative[smooth])
        if self.yade_layers is not None:
            layers, yade = self.yade_layers
            tau[yade], derivative[yade] = yade_wall_stress(u[yade], L["width_over_nu"][layers], L["density"][layers])
        factor = L["wall_factor"][index]
        return index, factor * tau, factor * derivative

    def residual(self, velocity: np.ndarray, with_jacobian: bool = True):
        """FluidProblem.residual of every scene: R (sum M,) and the block-diagonal bands (3, sum M).

        The drag reaction D_j it used stays in :attr:`reaction` (what
        :meth:`drag` gives at this velocity: a solution's drag_reaction).
        """
        L = self.layer
        stress, dstress = self.stress(velocity)
        reaction, drag_bands = self.drag(velocity, with_jacobian)
        self.reaction = reaction
        ext = self.ext
        residual = (stress[ext] - stress[ext - 1]) / L["dy"] + L["driving"] + reaction + L["source"]
        sink = self.wall_sink(velocity)
        if sink is not None:
            index, value, derivative = sink
            residual[index] = residual[index] - value
        if not with_jacobian:
            return residual, None
        below = dstress[ext - 1] / L["dy2"]
        below[self.lay_off] *= 2.0  # bed face: S_0 = U_0 / (dy/2)
        above = dstress[ext] / L["dy2"]
        bands = np.zeros((3, velocity.size))
        bands[1] = -above - below + drag_bands[0]
        if sink is not None:
            bands[1, index] -= derivative
        nonlast = self.nonlast
        coupling = above[nonlast] + drag_bands[1][nonlast]
        bands[0, nonlast + 1] = coupling  # J[j, j+1]
        bands[2, nonlast] = coupling  # J[j+1, j]
        return residual, bands

    def initial_profile(self) -> np.ndarray:
        """solver._initial_profile of every scene."""
        L, F = self.layer, self.face
        stress = self.integral_from_surface(L["driving"] + L["source"])
        K = F["K"]
        with np.errstate(divide="ignore", invalid="ignore"):
            rates = np.where(K > 0.0, np.sign(stress) * np.sqrt(np.abs(stress) / K), 0.0)
            faces = self.viscous_faces
            if faces is not None:
                V, Kv, tau = F["V"][faces], K[faces], stress[faces]
                denominator = V + np.sqrt(V**2 + 4.0 * Kv * np.abs(tau))
                rates[faces] = np.where(denominator > 0.0,
                                        2.0 * tau / np.where(denominator > 0.0, denominator, 1.0), 0.0)
        velocity = np.empty(self.lay_scene.size)
        velocity[self.lay_off] = self.scene["half_dy"] * rates[self.face_off]
        nonlast = self.nonlast
        running = self.segment_cumsum(rates[self.ext[nonlast]], self.lay_scene[nonlast], L["j"][nonlast])
        velocity[nonlast + 1] = velocity[self.lay_off][self.lay_scene[nonlast]] + running * L["dy"][nonlast]
        return velocity


#: the names of :func:`drag_law_constants`' lists in a problem's per-particle arrays, by law
_LAW_CONSTANT_NAMES = {"constant": ("cd",), "dallavalle": ("stokes",), "dallavalle_linear": ("stokes",),
                       "schiller_naumann": ("reynolds", "stokes", "stokes_slope")}


def drag_law_constants(law: str, params) -> tuple:
    """The drag law's per-scene constants of ``drag.drag_speed_product`` (one list per constant, a value per scene):
    constant C_D; dallavalle 4.8 sqrt(nu/d); dallavalle_linear 24.4 nu/d; schiller_naumann d/nu, 24 nu/d and
    24 nu/d 0.15 0.687; none ()."""
    if law == "constant":
        return ([p.drag_coefficient for p in params],)
    if law == "dallavalle":
        return ([4.8 * math.sqrt(p.kinematic_viscosity / p.diameter) for p in params],)
    if law == "dallavalle_linear":
        return ([24.4 * p.kinematic_viscosity / p.diameter for p in params],)
    if law == "schiller_naumann":
        stokes = [24.0 * p.kinematic_viscosity / p.diameter for p in params]
        return [p.diameter / p.kinematic_viscosity for p in params], stokes, [s * 0.15 * 0.687 for s in stokes]
    return ()


def _per_scene(values):
    return np.array(values, dtype=np.float64)


def _hindrance(params, p_scene, particle_c):
    """drag.hindrance_factor of each scene's particles, one call per distinct exponent; the scenes it refuses."""
    exponents = np.array([p.hindrance_exponent for p in params], dtype=np.float64)
    hindrance = np.ones_like(particle_c)
    errors = {}
    on = exponents[p_scene] != 0.0
    if not on.any():
        return hindrance, errors
    bad = on & (~np.isfinite(particle_c) | (particle_c < 0.0) | (particle_c >= 1.0))
    for s in np.unique(p_scene[bad]):
        try:
            hindrance_factor(particle_c[p_scene == s], params[s].hindrance_exponent)
        except ValueError as error:
            errors[int(s)] = error
    refused = np.zeros(len(params), dtype=bool)
    refused[list(errors)] = True
    for exponent in np.unique(exponents[exponents != 0.0]):
        chosen = (exponents[p_scene] == exponent) & ~refused[p_scene]
        if chosen.any():
            value = next(p.hindrance_exponent for p in params if p.hindrance_exponent == exponent)
            hindrance[chosen] = hindrance_factor(particle_c[chosen], value)
    return hindrance, errors
