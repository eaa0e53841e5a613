"""fbr: fixed-bed bioreactor models, discretisations, simulation and control.

The public API in one place; see docs/ for a tour.  An extension (a
spatial scheme, a controller, a model preset, a study measure) needs only
``import fbr_core``: the contracts (:class:`SpatialScheme`,
:class:`Controller`, :class:`ModelPreset`), their specs and registries
(:data:`SCHEMES`, :data:`CONTROLLERS`, :data:`MODELS`, :data:`MEASURES`) and
:class:`FieldSpec` for the settings a part declares are all here.

Parts installed from outside the repository are found through the
``fbr.parts`` entry points by :func:`load_plugins`; importing ``fbr_core``
does not load them (the ``fbr`` command and the dashboard call it at start).

No name exported here is also a module directly under ``fbr_core`` (the
functions ``run``, ``simulate`` and ``zero_dynamics`` live in
``experiment/``, ``solvers/`` and ``analysis/``), so importing a submodule
never replaces one of them.
"""

from fbr_core.analysis.operating import operating_point
from fbr_core.analysis.performance import indices as performance_indices
from fbr_core.analysis.stability import Spectrum, spectrum
from fbr_core.analysis.steady import discrete_steady_state, exact_steady_state
from fbr_core.analysis.zero_dynamics import zero_dynamics
from fbr_core.control.adaptive import AdaptiveLinearizingController, LeastSquaresEstimator
from fbr_core.control.base import CONTROLLERS, ControlContext, Controller, ControllerBase, ControllerSpec
from fbr_core.control.digital import Digital
from fbr_core.control.pi import PIController
from fbr_core.control.sensor import Sensor
from fbr_core.errors import ControlLawError, InputError, SimulationError, SteadyStateError, UnstableDiscretisation
from fbr_core.experiment.runner import run, spectrum_of
from fbr_core.experiment.scenarios import SCENARIOS, scenario_settings
from fbr_core.experiment.settings import FIELDS, Settings
from fbr_core.experiment.verdicts import assess
from fbr_core.fields import FieldSpec
from fbr_core.inputs import Constant, Inputs, PiecewiseLinear, Ramp, Step
from fbr_core.loops.loop_spectrum import closed_loop_spectrum
from fbr_core.model.base import MODELS, ModelPreset, ModelSpec
from fbr_core.model.files import load_model
from fbr_core.model.network import ReactionNetwork
from fbr_core.model.presets import Digester, TwoStepDigester
from fbr_core.plugins import load_plugins
from fbr_core.registry import Registry
from fbr_core.results import SimulationResult
from fbr_core.solvers.characteristics import characteristics_simulate
from fbr_core.solvers.closed_loop import simulate_closed_loop
from fbr_core.solvers.open_loop import simulate
from fbr_core.spatial.base import SCHEMES, SchemeSpec, SpatialScheme, make_scheme
from fbr_core.spatial.collocation import Collocation, differentiation_matrix, jacobi_roots, lagrange_matrix
from fbr_core.spatial.finite_differences import FiniteDifferences
from fbr_core.studies.evaluate import MEASURES, Measure, Study, evaluate, evaluate_many
from fbr_core.studies.sweep import sweep
from fbr_core.system import DiscreteSystem

__all__ = [
    # simulation, analysis and control
    "AdaptiveLinearizingController", "Digital", "LeastSquaresEstimator", "PIController", "Sensor",
    "closed_loop_spectrum", "operating_point", "performance_indices", "simulate_closed_loop", "zero_dynamics",
    "Collocation", "Constant", "Digester", "DiscreteSystem", "FiniteDifferences", "InputError", "Inputs",
    "PiecewiseLinear", "Ramp", "ReactionNetwork", "SCENARIOS", "Settings", "SimulationError",
    "SimulationResult", "Spectrum", "Step", "SteadyStateError", "TwoStepDigester", "UnstableDiscretisation",
    "ControlLawError", "characteristics_simulate", "differentiation_matrix", "discrete_steady_state",
    "exact_steady_state", "jacobi_roots", "lagrange_matrix", "make_scheme", "run", "scenario_settings", "simulate",
    "spectrum", "spectrum_of", "assess",
    # contracts, specs and registries of the parts
    "Registry", "FieldSpec", "FIELDS",
    "SCHEMES", "SchemeSpec", "SpatialScheme",
    "CONTROLLERS", "ControllerSpec", "Controller", "ControllerBase", "ControlContext",
    "MODELS", "ModelSpec", "ModelPreset", "load_plugins", "load_model",
    # studies
    "MEASURES", "Measure", "Study", "evaluate", "evaluate_many", "sweep",
]
__version__ = "0.1.0"
