"""fbr: fixed-bed bioreactor models, discretisations, simulation and control.

The public API in one place; see the README for a tour.
"""

from .characteristics import characteristics_simulate
from .closed_loop import closed_loop_spectrum, operating_point, simulate_closed_loop
from .controllers import AdaptiveLinearizingController, Digital, LeastSquaresEstimator, PIController, Sensor
from .performance import indices as performance_indices
from .zero_dynamics import zero_dynamics
from .collocation import Collocation, differentiation_matrix, jacobi_roots, lagrange_matrix
from .discretise import DiscreteSystem, make_scheme
from .finite_differences import FiniteDifferences
from .inputs import Constant, PiecewiseLinear, Ramp, Step
from .model import Digester, ReactionNetwork, TwoStepDigester
from .results import SimulationResult
from .run import UnstableDiscretisation, run, spectrum_of
from .scenarios import SCENARIOS, scenario_settings
from .settings import InputError, Settings
from .simulate import Inputs, SimulationError, simulate
from .stability import Spectrum, spectrum
from .steady import SteadyStateError, discrete_steady_state, exact_steady_state

__all__ = [
    "AdaptiveLinearizingController", "Digital", "LeastSquaresEstimator", "PIController", "Sensor",
    "closed_loop_spectrum", "operating_point", "performance_indices", "simulate_closed_loop", "zero_dynamics",
    "Collocation", "Constant", "Digester", "DiscreteSystem", "FiniteDifferences", "InputError", "Inputs",
    "PiecewiseLinear", "Ramp", "ReactionNetwork", "SCENARIOS", "Settings", "SimulationError",
    "SimulationResult", "Spectrum", "Step", "SteadyStateError", "TwoStepDigester", "UnstableDiscretisation",
    "characteristics_simulate", "differentiation_matrix", "discrete_steady_state", "exact_steady_state",
    "jacobi_roots", "lagrange_matrix", "make_scheme", "run", "scenario_settings", "simulate", "spectrum",
    "spectrum_of",
]
__version__ = "0.1.0"
