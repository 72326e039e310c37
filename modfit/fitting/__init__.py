"""Model-agnostic fitting: MLE, MAP, Laplace, hierarchical EM, model comparison, results.

Every fitter works on any :class:`modfit.models.spec.ModelSpec`, in the
unbounded space of :mod:`modfit.fitting.transforms`. See ``docs/fitting.md``.
"""

from modfit.fitting.bms import BMSResult, bms, exceedance
from modfit.fitting.compare import compare
from modfit.fitting.hierarchical import fit_hierarchical
from modfit.fitting.laplace import LaplaceResult, hessian_fd, hessian_from_gradient, laplace
from modfit.fitting.optimize import ConvergenceWarning, fit_subject, fit_subjects
from modfit.fitting.results import FitResult, SubjectFit
from modfit.fitting.transforms import Transform

__all__ = [
    "BMSResult",
    "ConvergenceWarning",
    "FitResult",
    "LaplaceResult",
    "SubjectFit",
    "Transform",
    "bms",
    "compare",
    "exceedance",
    "fit_hierarchical",
    "fit_subject",
    "fit_subjects",
    "hessian_fd",
    "hessian_from_gradient",
    "laplace",
]
