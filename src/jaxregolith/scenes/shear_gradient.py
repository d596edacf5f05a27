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
``benchmarks/shear_gradient_quality.py``). The horizon is the dig's
(:data:`~.tangent.HORIZON_STEPS`), rounded to whole servo intervals.

* **The records' derivatives.** d tau / d theta and d sigma / d theta for every record of the
  shear (tau the shear stress on the upper half and the platen, sigma the platen's normal
  stress), with the platen's motion held as the servo set it in the run.
* **At constant normal stress** (an option). In the test the servo holds sigma; in a window
  of the tangent the platen's motion is fixed, so a parameter that stiffens the contacts
  raises sigma too. :meth:`ShearSensitivity.peak` with a ``slope`` takes out what the servo
  would do along the envelope, ``d tau|_sigma = d tau - tan(phi) d sigma``. It shortens a
  derivative the window already gives too short (docs/dem-shear-calibration.md), so the
  calibrator uses the platen-held one by default.
* **Peak and residual** are the means of the records that
  :func:`~.mohr_coulomb.peak_window` and :func:`~.mohr_coulomb.residual_window` pick, and so
  are their derivatives (the peak's window is held where the run put it).

**Two passes.** A record's derivative depends only on the steps since its restart, so the
peak's needs forward mode only in the restart blocks of the peak's window: the test is run
plainly first, keeping the state at every restart, and those blocks are run again in forward
mode (``windows=("peak",)``, the default): the same estimator at about the cost of the plain
test, where forward mode over the whole shear (``windows=None``) costs about 1 + P tests.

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
from jaxregolith.scenes.tangent import (HORIZON_STEPS, MAX_REALLOCATIONS, stretch_jit,
                                        zero_tangent)

__all__ = ["HORIZON_STEPS", "ShearSensitivity", "shear_sensitivity", "with_values"]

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
        unit of each parameter] of each of the shear's K records (NaN for records outside
        the ``windows`` asked for).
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
        if not np.all(np.isfinite(g)):
            raise InputError("these records' derivatives were not computed: run "
                             "shear_sensitivity with windows naming them (or None)",
                             parameter="windows")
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


class _Recorder:
    """shear_once's ``advance`` for the first of two passes: the engine's own driver, and each
    shear interval's walls and, where the tangent restarts, its start state."""

    def __init__(self, every: int):
        self.every, self.k, self.starts, self.walls = every, 0, {}, []

    def __call__(self, state, params, cfg, walls, n_steps, shearing):
        if shearing:
            if self.k % self.every == 0:
                self.starts[self.k] = state
            self.walls.append(tuple(walls))
            self.params, self.cfg, self.n, self.k = params, cfg, n_steps, self.k + 1
        res = dem.simulate(state, params, cfg, walls, n_steps=n_steps, chunk=n_steps)
        return res.state, res.outputs.wall_force


def _blocks_again(rec: _Recorder, names, records) -> tuple[dict, int]:
    """The second pass: the restart blocks that hold ``records`` run again from their
    stored start states in forward mode; {record: [P, W, 3] derivative}, forced restarts."""
    out, forced = {}, 0
    for b in sorted({(k // rec.every) * rec.every for k in records}):
        runner = _Runner(names, rec.every)
        runner.k, state = b, rec.starts[b]
        for k in range(b, min(b + rec.every, rec.k)):
            state, _ = runner(state, rec.params, rec.cfg, rec.walls[k], rec.n, True)
            out[k] = runner.d_f[-1]
        forced += runner.forced
    return out, forced


def shear_sensitivity(spec: ShearSpec, sp: Specimen, sigma: float, names, *,
                      horizon: int = HORIZON_STEPS, values=None, windows=("peak",),
                      progress=False, dtype=None) -> ShearSensitivity:
    """Consolidate and shear the specimen ``sp`` at ``sigma`` [Pa] as
    :func:`~.shear.shear_once` does, with the derivatives of its records with respect to the
    particle--particle parameters ``names`` (module docstring); ``values`` (one per name)
    replace the materials' values first. ``horizon`` [steps] is rounded to whole servo
    intervals (at least one).

    ``windows``: the records whose derivatives are wanted, ``"peak"`` and/or ``"residual"``:
    the test is run plainly, keeping the state at every restart of the tangent, and only the
    restart blocks that hold those records are run again in forward mode (the derivative of
    a record depends only on the steps since its block began, so this is the same estimator
    at about the cost of the plain test); the other records' derivatives are NaN.
    ``windows=None``: every record, the whole shear in forward mode (about 1 + P plain
    tests)."""
    names = tuple(names)
    if not names:
        raise InputError("names: give one or more particle-particle parameters to "
                         "differentiate with respect to", parameter="names")
    if not (isinstance(horizon, int) and horizon >= 1):
        raise InputError(f"horizon = {horizon!r} must be an integer >= 1 (steps)",
                         parameter="horizon")
    bad = [w for w in (windows or ()) if w not in ("peak", "residual")]
    if bad:
        raise InputError(f"windows = {windows!r}: choose from 'peak', 'residual' (or None: "
                         "every record)", parameter="windows")
    if values is not None:
        spec = with_values(spec, names, values)
    every = max(int(round(horizon / spec.servo_steps)), 1)
    if windows is None:
        runner = _Runner(names, every)
        run = shear_once(spec, sp, sigma, progress=progress, dtype=dtype, advance=runner)
        d_f, forced = np.stack(runner.d_f), runner.forced  # [K, P, W, 3]
    else:
        rec = _Recorder(every)
        run = shear_once(spec, sp, sigma, progress=progress, dtype=dtype, advance=rec)
        wanted = set()
        if "peak" in windows:
            wanted |= set(range(rec.k)[peak_window(run.shear_stress_Pa)])
        if "residual" in windows:
            wanted |= set(np.flatnonzero(residual_window(run.displacement_m)).tolist())
        got, forced = _blocks_again(rec, names, wanted)
        d_f = np.full((rec.k, len(names)) + next(iter(got.values())).shape[1:], np.nan)
        for k, v in got.items():
            d_f[k] = v
    _, _, width, _ = _geometry(spec)
    area = width * width
    d_tau = -(d_f[:, :, _UPPER, 0] + d_f[:, :, _PLATEN, 0]) / area
    d_sigma = d_f[:, :, _PLATEN, 2] / area
    x = np.array([spec.mats.particle_contact(n) for n in names])
    return ShearSensitivity(run, names, x, d_tau, d_sigma, every * spec.servo_steps, forced)


def with_values(spec: ShearSpec, names, values) -> ShearSpec:
    """``spec`` with the particle--particle ``names`` set to ``values`` in its materials (the
    specimen is the caller's: a specimen poured once can be sheared at every trial)."""
    return replace(spec, materials=spec.mats.with_particle_contact(dict(zip(names, values))))
