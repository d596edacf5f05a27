"""A fit's result in user-facing form: estimates, standard errors and intervals in display units,
what the data determine, where the fixed values came from, and its JSON form.

The plain-text report and the warnings are written by :mod:`.report`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from jaxregolith import params
from jaxregolith.calibrate import report as _report
from jaxregolith.calibrate.core import FitArrays
from jaxregolith.calibrate.curves import CurveSet, TorqueCurve
from jaxregolith.calibrate.fixed import LIBRARY_NAMES, FixedValue
from jaxregolith.calibrate.problem import UNITS, FitSpec, Problem, soil_of, to_display
from jaxregolith.calibrate.uncertainty import SINGULAR_RCOND

__all__ = ["FitResult", "Z95"]

Z95 = 1.959963984540054  # two-sided 95% normal quantile (n - k is in the hundreds here)


@dataclass
class FitResult:
    """A fit with its uncertainty, in user-facing form.

    ``estimates``, ``std_errors``, ``ci95`` map parameter names to display units (cohesion Pa,
    friction_angle deg, density kg/m^3); ``arrays`` holds the raw
    :class:`~jaxregolith.calibrate.core.FitArrays`. ``fixed`` maps each non-fitted parameter to
    its value (display units) and ``fixed_sources`` to where that value came from
    (:class:`~jaxregolith.calibrate.fixed.FixedValue`).
    """

    spec: FitSpec
    problem: Problem
    curves: CurveSet
    labels: list[str]
    solver: str
    arrays: FitArrays
    fixed: dict[str, float]
    warnings: list[str] = field(default_factory=list)
    source_curves: list[TorqueCurve] = field(default_factory=list)
    fixed_sources: dict[str, FixedValue] = field(default_factory=dict)
    option_names: dict[str, str] = field(default_factory=lambda: dict(LIBRARY_NAMES))

    @property
    def names(self) -> tuple[str, ...]:
        return self.spec.free

    @property
    def estimates(self) -> dict[str, float]:
        p = np.asarray(self.arrays.p)
        return {n: float(to_display(n, p[i])) for i, n in enumerate(self.names)}

    @property
    def std_errors(self) -> dict[str, float]:
        se = np.asarray(self.arrays.uncertainty.std_errors)
        return {n: float(to_display(n, se[i])) for i, n in enumerate(self.names)}

    @property
    def ci95(self) -> dict[str, tuple[float, float]]:
        return {
            n: (self.estimates[n] - Z95 * self.std_errors[n], self.estimates[n] + Z95 * self.std_errors[n])
            for n in self.names
        }

    @property
    def correlation(self) -> dict[str, dict[str, float]]:
        c = np.asarray(self.arrays.uncertainty.correlation)
        return {a: {b: float(c[i, j]) for j, b in enumerate(self.names)} for i, a in enumerate(self.names)}

    @property
    def condition_number(self) -> float:
        return float(self.arrays.uncertainty.condition_number)

    @property
    def identifiable(self) -> bool:
        return self.condition_number < 0.99 / SINGULAR_RCOND

    @property
    def rms_Nm(self) -> float:
        return float(self.arrays.rms)

    @property
    def sigma_Nm(self) -> float:
        """The residual standard deviation sqrt(RSS / (n - k)) [N m]."""
        return float(np.sqrt(self.arrays.uncertainty.sigma2))

    @property
    def success(self) -> bool:
        return bool(self.arrays.converged) and math.isfinite(float(self.arrays.rss))

    @property
    def soil(self) -> params.Soil:
        return soil_of(self.spec, self.problem, self.arrays.p)

    def weakest_direction(self) -> dict[str, float]:
        """Unit combination (in column-scaled units) the data determine worst."""
        v = np.asarray(self.arrays.uncertainty.eigenvectors)[:, 0]
        v = v * np.sign(v[np.argmax(np.abs(v))])
        return {n: float(v[i]) for i, n in enumerate(self.names)}

    def lack_of_fit(self) -> dict[str, float]:
        """The lack-of-fit statistic (see :func:`jaxregolith.calibrate.report.lack_of_fit`)."""
        return _report.lack_of_fit(self)

    def to_dict(self) -> dict:
        return {
            "estimates": self.estimates,
            "std_errors": self.std_errors,
            "ci95": {n: list(v) for n, v in self.ci95.items()},
            "units": {n: UNITS[n] for n in self.names},
            "correlation": self.correlation,
            "condition_number": self.condition_number,
            "identifiable": self.identifiable,
            "weakest_direction": self.weakest_direction(),
            "rms_Nm": self.rms_Nm,
            "sigma_Nm": self.sigma_Nm,
            "lack_of_fit": self.lack_of_fit(),
            "n_samples": int(self.arrays.n),
            "iterations": int(self.arrays.iterations),
            "success": self.success,
            "solver": self.solver,
            "model": {
                "model": self.spec.config.model,
                "failure_angle": self.spec.config.failure_angle,
                "rake_law": self.spec.config.rake_law,
            },
            "fixed": self.fixed,
            "fixed_sources": {
                n: {"source": fv.source, "description": fv.describe(self.option_names)}
                for n, fv in self.fixed_sources.items()
            },
            "curves": self.labels,
            "warnings": self.warnings,
        }

    def report(self) -> str:
        """A plain-text report: estimates +- standard errors, 95% intervals, fit RMS, where the
        fixed values came from, warnings (:func:`jaxregolith.calibrate.report.format_report`)."""
        return _report.format_report(self)
