"""Soil-parameter identification from torque curves (the project's issue 3).

Least squares on the torque residuals of the analytic excavation models, any subset of
(cohesion [Pa], friction_angle [rad inside / deg at the edges], density [kg/m^3]) free within
physical bounds; Gauss-Newton uncertainty, identifiability diagnostics and profile likelihoods;
prediction at another gravity or entry angle with a delta-method band; an on-orbit recursive
estimator. Typical use::

    from jaxregolith import calibrate
    curves = calibrate.load_curves(paths)            # torque-curve CSV files
    result = calibrate.fit(curves, "cohesion,friction_angle,density")
    print(result.report())                           # estimates +- SE, RMS, warnings
    moon = calibrate.predict(result, gravity="moon")  # curve, confidence band, prediction interval

Non-fitted parameters come from ``fixed=``, then the files' metadata, then a named preset
``soil=`` (:mod:`.fixed`); there is no silent default.

Modules: :mod:`.curves` (data types, loading), :mod:`.fixed` (where fixed values come from),
:mod:`.problem` (parameters, bounds, residuals), :mod:`.normal` (reparametrisation and normal
equations, shared by batch and online), :mod:`.solvers` (LM, optax, jaxopt via
:mod:`._jaxopt_backend`), :mod:`.uncertainty`, :mod:`.core` (the compiled fit: fit_arrays,
fit_batch), :mod:`.fitting` (fit), :mod:`.result` and :mod:`.report` (FitResult, its report and
warnings), :mod:`.profiles`, :mod:`.prediction`, :mod:`.online`, :mod:`.synthetic`, :mod:`.plots`.
Float64 is expected for identification (``jax.config.update("jax_enable_x64", True)``).
"""

from jaxregolith.calibrate.curves import (
    CurveSet,
    TorqueCurve,
    curve_from_file,
    curve_labels,
    load_curves,
    stack_curves,
)
from jaxregolith.calibrate.core import FitArrays, fit_arrays, fit_batch, loss
from jaxregolith.calibrate.fitting import fit
from jaxregolith.calibrate.fixed import FixedValue, resolve_fixed
from jaxregolith.calibrate.prediction import Prediction, predict
from jaxregolith.calibrate.profiles import Profile, profile
from jaxregolith.calibrate.result import FitResult
from jaxregolith.calibrate.online import (
    OnlineState,
    RecursiveState,
    Sample,
    recursive_estimates,
    recursive_init,
    recursive_run,
    recursive_update,
    recursive_updater,
    online_estimates,
    online_init,
    online_run,
    online_update,
)
from jaxregolith.calibrate.problem import (
    DEFAULT_BOUNDS,
    PARAMETERS,
    UNITS,
    FitSpec,
    Problem,
    make_problem,
    model_torque,
    parse_free,
)
from jaxregolith.calibrate.solvers import SOLVERS, SolverOptions
from jaxregolith.calibrate.synthetic import synthetic_curve, synthetic_curves
from jaxregolith.calibrate.uncertainty import Uncertainty, gauss_newton

__all__ = [
    "CurveSet",
    "DEFAULT_BOUNDS",
    "FitArrays",
    "FitResult",
    "FitSpec",
    "FixedValue",
    "OnlineState",
    "PARAMETERS",
    "Prediction",
    "RecursiveState",
    "recursive_estimates",
    "recursive_init",
    "recursive_run",
    "recursive_update",
    "recursive_updater",
    "Problem",
    "Profile",
    "SOLVERS",
    "Sample",
    "SolverOptions",
    "TorqueCurve",
    "UNITS",
    "Uncertainty",
    "curve_from_file",
    "curve_labels",
    "fit",
    "fit_arrays",
    "fit_batch",
    "gauss_newton",
    "load_curves",
    "loss",
    "make_problem",
    "model_torque",
    "online_estimates",
    "online_init",
    "online_run",
    "online_update",
    "parse_free",
    "predict",
    "profile",
    "resolve_fixed",
    "stack_curves",
    "synthetic_curve",
    "synthetic_curves",
]
