"""The direct shear test's peak and residual shear stress as differentiable functions of the
DEM's particle--particle contact parameters (issue 14, item 1): the restarted forward-mode
estimator of the excavation (:mod:`.dig_gradient`) applied to the shear box.

A shear test's stress depends on the contact parameters through the whole history of the
specimen, which is chaotic, as the dig's is. The estimator is the dig's default: during the
shear every servo interval is run in forward mode (:func:`~.tangent.stretch`: one tangent
per parameter), and the tangent is set to zero every ``horizon`` steps, so the derivative of
each record holds the dependence on the parameters through the steps since the last restart
only -- the contact forces' own response on the fabric the specimen has, not how the fabric
would have grown differently (the estimator's bias, measured by
``benchmarks/dem_gradient_quality.py --observable shear``).

* **The records' derivatives.** d tau / d theta and d sigma / d theta for every record of the
  shear (tau the shear stress on the upper half and the platen, sigma the platen's normal
  stress), with the platen's motion held as the servo set it in the run.
* **At constant normal stress.** In the test the servo holds sigma; in a window of the
  tangent the platen's motion is fixed, so a parameter that stiffens the contacts raises
  sigma too. What the servo would do is taken out along the envelope:
  ``d tau|_sigma = d tau - tan(phi) d sigma``, with ``tan(phi)`` the slope of the envelope
  (:meth:`ShearSensitivity.peak`'s ``slope``, the calibrator gives the pours' own).
* **Peak and residual** are the means of the records that
  :func:`~.mohr_coulomb.peak_window` and :func:`~.mohr_coulomb.residual_window` pick, and so
  are their derivatives (the peak's window is held where the run put it).

A stretch whose pair list overflowed is redone with grown lists from its start state, the
tangent restarted there (its lists' shapes change): counted in ``forced_restarts``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import jax.numpy as jnp
import numpy as np

from jaxregolith import dem
from jaxregolith.dem.driver import DEMDivergenceError, grow_lists
from jaxregolith.dem.state import OK
from jaxregolith.errors import InputError
from jaxregolith.scenes.mohr_coulomb import peak_window, residual_window
from jaxregolith.scenes.shear import ShearRun, ShearSpec, Specimen, _geometry, shear_once
from jaxregolith.scenes.tangent import stretch_jit, zero_tangent

__all__ = ["HORIZON_STEPS", "ShearSensitivity", "shear_sensitivity", "with_values"]

#: The default estimator's truncation horizon [steps] (the dig's, docs/dem-gradients.md):
#: rounded to whole servo intervals.
HORIZON_STEPS = 100
#: A stretch whose lists overflowed is redone with grown lists at most this often.
MAX_REALLOCATIONS = 20

# the walls of the test (shear.py's order): floor, lower box, upper box, platen
_UPPER, _PLATEN = 2, 3


def _wall_forces(out):
    """Every wall's force at every step (the shear test reads the upper box and the platen)."""
    return out.wall_force


@dataclass(frozen=True)
class ShearSensitivity:
    """One shear run and the derivatives of its records with respect to ``names``.

    Attributes:
      run: the :class:`~.shear.ShearRun` (the records as the plain test gives them).
      names: the parameters. x: their values in the run.
      d_tau, d_sigma: [K, P] d shear stress / d theta and d normal stress / d theta [Pa per
        unit of each parameter] of each of the shear's K records.
      horizon_steps: the tangent's restart interval. forced_restarts: restarts an overflow
        forced (module docstring).
    """

    run: ShearRun
    names: tuple
    x: np.ndarray
    d_tau: np.ndarray
    d_sigma: np.ndarray
    horizon_steps: int
    forced_restarts: int

    def _at(self, rows, slope):
        g = self.d_tau[rows].mean(axis=0)
        return g if slope is None else g - slope * self.d_sigma[rows].mean(axis=0)

    def peak(self, slope=None):
        """(peak shear stress [Pa], its gradient [P]); with ``slope`` (the envelope's
        tan phi), the gradient at constant normal stress."""
        return self.run.peak_Pa, self._at(peak_window(self.run.shear_stress_Pa), slope)

    def residual(self, slope=None):
        """(residual shear stress [Pa], its gradient [P]), as :meth:`peak`."""
        return self.run.residual_Pa, self._at(residual_window(self.run.displacement_m), slope)


class _Runner:
    """shear_once's ``advance``: consolidation with the engine's own driver, the shear in
    forward mode with the tangent restarted every ``every`` servo intervals."""

    def __init__(self, names, every: int):
        self.names, self.every = names, every
        self.k, self.tangent, self.forced = 0, None, 0
        self.d_f = []  # per shear interval: [P, W, 3] mean wall-force derivative

    def __call__(self, state, params, cfg, walls, n_steps, shearing):
        if not shearing:
            res = dem.simulate(state, params, cfg, walls, n_steps=n_steps, chunk=n_steps)
            return res.state, res.outputs.wall_force
        x = jnp.stack([jnp.asarray(getattr(params.pp, n), state.particles.pos.dtype)
                       for n in self.names])
        if self.k % self.every == 0:
            self.tangent = zero_tangent(state, self.names)
        tangent = self.tangent
        for _ in range(MAX_REALLOCATIONS + 1):
            seen, t_seen, t_final, aux = stretch_jit(state, tangent, params, cfg, tuple(walls),
                                                     self.names, x, n_steps, _wall_forces)
            if not bool(aux[1]):
                break
            state = grow_lists(state, aux[0], cfg, walls)
            tangent = zero_tangent(state, self.names)
            self.forced += 1
        else:
            raise RuntimeError(f"the shear's pair list still overflows after "
                               f"{MAX_REALLOCATIONS} reallocations")
        final, bad = aux[0], int(aux[3])
        if bad != OK:
            raise DEMDivergenceError(f"the shear's state became non-finite at step {bad}; "
                                     "reduce the time step or check the parameters",
                                     step=bad, state=state)
        self.tangent, self.k = t_final, self.k + 1
        self.d_f.append(np.asarray(t_seen).mean(axis=1))
        return final, np.asarray(seen)


def shear_sensitivity(spec: ShearSpec, sp: Specimen, sigma: float, names, *,
                      horizon: int = HORIZON_STEPS, values=None, progress=False,
                      dtype=None) -> ShearSensitivity:
    """Consolidate and shear the specimen ``sp`` at ``sigma`` [Pa] as
    :func:`~.shear.shear_once` does, with the derivatives of every record with respect to
    the particle--particle parameters ``names`` (module docstring); ``values`` (one per
    name) replace the materials' values first. ``horizon`` [steps] is rounded to whole servo
    intervals (at least one)."""
    names = tuple(names)
    if not names:
        raise InputError("names: give one or more particle-particle parameters to "
                         "differentiate with respect to", parameter="names")
    if not (isinstance(horizon, int) and horizon >= 1):
        raise InputError(f"horizon = {horizon!r} must be an integer >= 1 (steps)",
                         parameter="horizon")
    if values is not None:
        spec = with_values(spec, names, values)
    runner = _Runner(names, max(int(round(horizon / spec.servo_steps)), 1))
    run = shear_once(spec, sp, sigma, progress=progress, dtype=dtype, advance=runner)
    _, _, width, _ = _geometry(spec)
    area = width * width
    d_f = np.stack(runner.d_f)  # [K, P, W, 3]
    d_tau = -(d_f[:, :, _UPPER, 0] + d_f[:, :, _PLATEN, 0]) / area
    d_sigma = d_f[:, :, _PLATEN, 2] / area
    x = np.array([spec.mats.particle_contact(n) for n in names])
    return ShearSensitivity(run, names, x, d_tau, d_sigma,
                            runner.every * spec.servo_steps, runner.forced)


def with_values(spec: ShearSpec, names, values) -> ShearSpec:
    """``spec`` with the particle--particle ``names`` set to ``values`` in its materials (the
    specimen is the caller's: a specimen poured once can be sheared at every trial)."""
    return replace(spec, materials=spec.mats.with_particle_contact(dict(zip(names, values))))
