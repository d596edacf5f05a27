"""The user-facing fit: checks the request, fills in the fixed parameters (saying where each came
from), runs the compiled fit and wraps it in a :class:`~jaxregolith.calibrate.result.FitResult`
with its warnings.

The compiled core is :mod:`.core`; the result and its report are :mod:`.result` and
:mod:`.report`; profile likelihoods :mod:`.profiles`; predictions :mod:`.prediction`. The names
this module used to hold (``FitArrays``, ``fit_arrays``, ``fit_batch``, ``loss``, ``profile``,
``predict``, ...) are re-exported here and from :mod:`jaxregolith.calibrate`.
"""

from __future__ import annotations

from typing import Mapping, Sequence

from jaxregolith.calibrate import solvers
from jaxregolith.calibrate.core import FitArrays, fit_arrays, fit_batch, loss
from jaxregolith.calibrate.curves import TorqueCurve, curve_labels, stack_curves
from jaxregolith.calibrate.fixed import LIBRARY_NAMES, resolve_fixed
from jaxregolith.calibrate.prediction import Prediction, predict
from jaxregolith.calibrate.problem import PARAMETERS, make_problem, parse_free
from jaxregolith.calibrate.profiles import Profile, profile
from jaxregolith.calibrate.report import fit_warnings, identifiability_warnings
from jaxregolith.calibrate.result import Z95, FitResult
from jaxregolith.errors import InputError
from jaxregolith.excavation import ModelConfig

__all__ = [
    "FitArrays",
    "FitResult",
    "Profile",
    "Prediction",
    "fit",
    "fit_arrays",
    "fit_batch",
    "identifiability_warnings",
    "loss",
    "profile",
    "predict",
    "Z95",
]


def fit(
    curves: Sequence[TorqueCurve],
    free: str | Sequence[str] = PARAMETERS,
    *,
    config: ModelConfig = ModelConfig(),
    solver: str = "lm",
    fixed: Mapping[str, float] | None = None,
    soil: str | None = None,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    n_starts: int = 4,
    options: solvers.SolverOptions = solvers.SolverOptions(),
    pad_to: int | None = None,
    option_names: Mapping[str, str] | None = None,
) -> FitResult:
    """Least-squares fit of soil parameters to torque curves.

    Args:
      curves: one or more :class:`~jaxregolith.calibrate.curves.TorqueCurve` (any mix of entry
        angles and gravities; one soil).
      free: the fitted parameters, a subset of ``cohesion``, ``friction_angle``, ``density``
        (a comma-separated string or a sequence).
      config: the excavation model (:class:`~jaxregolith.excavation.ModelConfig`).
      solver: one of :data:`~jaxregolith.calibrate.solvers.SOLVERS`.
      fixed: values of non-fitted parameters in display units (Pa, deg, kg/m^3; also
        ``adhesion``, ``surcharge``). A parameter both in ``free`` and ``fixed`` is an error.
      soil: a JLU-6 preset (``loose``, ``medium``, ``dense``) for the non-fitted parameters that
        neither ``fixed`` nor the curves' metadata give. Nothing else fills them in
        (:mod:`jaxregolith.calibrate.fixed`): with none of the three, the fit raises.
      bounds: physical bounds of fitted parameters in display units (default
        :data:`~jaxregolith.calibrate.problem.DEFAULT_BOUNDS`).
      n_starts: size of the multi-start design (centre + Halton points), >= 1.
      pad_to: pad curves to this many samples (one compile for data of different lengths).
      option_names: how error messages and the report call ``fixed``, ``soil`` and ``free``
        (the command line passes ``--fixed``, ``--soil``, ``--fit``).

    Returns:
      :class:`~jaxregolith.calibrate.result.FitResult` with estimates, standard errors,
      correlations, condition number, the fixed values with their sources, and warnings
      (identifiability, lack of fit, extrapolation).
    """
    names = {**LIBRARY_NAMES, **(option_names or {})}
    if solver not in solvers.SOLVERS:
        raise InputError(f"unknown solver {solver!r}; choose one of {', '.join(solvers.SOLVERS)}")
    curves = list(curves)
    if not curves:
        raise InputError("no torque curves to fit")
    free_t = parse_free(free)
    sources = resolve_fixed(curves, free_t, fixed, soil, names=names)
    values = {n: fv.value for n, fv in sources.items()}
    try:
        spec, problem = make_problem(curves, free_t, config, values, bounds, names=names)
    except InputError as exc:
        fv = sources.get(getattr(exc, "parameter", None))
        if fv is None or fv.source == "fixed":
            raise
        raise InputError(f"{exc} (the value {fv.describe(names)})") from None
    n_total = sum(c.n for c in curves)
    if n_total <= spec.k:
        raise InputError(
            f"{n_total} samples cannot determine {spec.k} parameters (need more than {spec.k})"
        )
    stacked = stack_curves(curves, pad_to=pad_to)
    arrays = fit_arrays(spec, problem, stacked, solver=solver, options=options, n_starts=n_starts)
    # Adhesion and surcharge (not in the paper's torque) are reported only when not zero.
    shown = {n: fv for n, fv in sources.items() if n in PARAMETERS or fv.value != 0.0}
    result = FitResult(
        spec=spec,
        problem=problem,
        curves=stacked,
        labels=curve_labels(curves),
        solver=solver,
        arrays=arrays,
        fixed={n: fv.value for n, fv in shown.items()},
        source_curves=curves,
        fixed_sources=shown,
        option_names=names,
    )
    result.warnings = fit_warnings(result, curves)
    return result
