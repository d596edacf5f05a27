"""Profile likelihood of one fitted parameter: the others refitted on a grid of its values.

Delta chi^2(v) = (RSS(v) - RSS_min) / sigma^2, with the other free parameters refitted at every
grid value by the compiled Levenberg-Marquardt of :mod:`.core` (vmapped over the grid,
warm-started from the estimate); the 95 % interval is where it stays below 3.84 (chi^2_1).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import partial
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

from jaxregolith.calibrate import solvers
from jaxregolith.calibrate.core import fit_core
from jaxregolith.calibrate.problem import FitSpec, Problem, residuals, to_display
from jaxregolith.errors import InputError

if TYPE_CHECKING:  # type hints only
    from jaxregolith.calibrate.result import FitResult

__all__ = ["Profile", "profile"]


@dataclass
class Profile:
    """Profile likelihood of one parameter (display units).

    ``delta_chi2[i] = (RSS(values[i]) - RSS_min) / sigma^2`` with the other free parameters refitted;
    ``interval`` is where it stays below 3.84 (95%), with ``None`` for an end that runs into the
    grid's edge (at a physical bound: the data do not bound the parameter on that side).
    """

    name: str
    values: np.ndarray
    delta_chi2: np.ndarray
    interval: tuple[float | None, float | None]
    estimate: float


@partial(jax.jit, static_argnames=("spec", "sub", "j", "options"))
def _profile_arrays(spec, sub, j, options, problem, curves, grid, u_best):
    others = [i for i in range(spec.k) if i != j]
    name = spec.free[j]

    def one(v):
        base = replace(problem.base_soil, **{name: v})
        if sub.k == 0:
            r = residuals(sub, Problem(base, problem.lo[:0], problem.hi[:0]), curves, problem.lo[:0])
            return jnp.sum(r * r)
        subp = Problem(base, problem.lo[jnp.asarray(others)], problem.hi[jnp.asarray(others)])
        starts = jnp.stack([u_best[jnp.asarray(others)], jnp.zeros(sub.k, u_best.dtype)])
        return fit_core(sub, "lm", options, subp, curves, starts).rss

    return jax.vmap(one)(grid)


def profile(
    result: FitResult,
    name: str,
    n_grid: int = 21,
    span: float = 4.0,
    options: solvers.SolverOptions = solvers.SolverOptions(),
) -> Profile:
    """Profile likelihood of the fitted parameter ``name`` on ``n_grid`` values.

    The grid spans the estimate +- ``span`` standard errors, clipped to the bounds; where the data
    do not identify the parameter (huge SE) it spans the whole bounds. The other free parameters
    are refitted at every grid value (vmapped LM, warm-started from the estimate).
    """
    if name not in result.names:
        raise InputError(f"{name!r} was not fitted (fitted: {', '.join(result.names)})")
    j = result.names.index(name)
    lo, hi = float(result.problem.lo[j]), float(result.problem.hi[j])
    width = hi - lo
    p_hat = float(result.arrays.p[j])
    se = float(result.arrays.uncertainty.std_errors[j])
    a = max(p_hat - span * se, lo + 1e-3 * width)
    b = min(p_hat + span * se, hi - 1e-3 * width)
    if not (np.isfinite(a) and np.isfinite(b)) or b <= a:
        a, b = lo + 1e-3 * width, hi - 1e-3 * width
    grid = np.linspace(a, b, n_grid)
    sub = FitSpec(free=tuple(n for n in result.names if n != name), config=result.spec.config)
    rss = np.asarray(
        _profile_arrays(
            result.spec,
            sub,
            j,
            options,
            result.problem,
            result.curves,
            jnp.asarray(grid, result.problem.lo.dtype),
            result.arrays.u,
        )
    )
    rss_min = min(float(result.arrays.rss), float(np.min(rss)))
    sigma2 = float(result.arrays.uncertainty.sigma2)
    d = (rss - rss_min) / sigma2
    thr = 3.841458820694124  # chi2_1 95% quantile
    below = d <= thr
    i_min = int(np.argmin(d))

    def crossing(step):
        i = i_min
        while 0 <= i + step < n_grid and below[i + step]:
            i += step
        if not (0 <= i + step < n_grid):
            return None
        x0, x1, y0, y1 = grid[i], grid[i + step], d[i], d[i + step]
        return float(x0 + (thr - y0) * (x1 - x0) / (y1 - y0))

    left, right = crossing(-1), crossing(+1)
    disp = lambda x: None if x is None else float(to_display(name, x))  # noqa: E731
    return Profile(
        name=name,
        values=np.asarray(to_display(name, grid)),
        delta_chi2=d,
        interval=(disp(left), disp(right)),
        estimate=float(to_display(name, p_hat)),
    )
