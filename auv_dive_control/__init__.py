"""auv_dive_control: diving control laws (paper, robust, pid, backstepping), pure numpy."""
from auv_dive_control.errors import ParameterError
from auv_dive_control.laws import law_names, make_batch_controller, make_controller, update_params
from auv_dive_control.params import ControllerParams, load_params_file, validate
from auv_dive_control.reference import Reference, ReferencePrefilter, SinusoidReference
from auv_dive_control.state import VehicleState

__all__ = ['ParameterError', 'law_names', 'make_batch_controller', 'make_controller',
           'update_params', 'ControllerParams', 'load_params_file', 'validate', 'Reference',
           'ReferencePrefilter', 'SinusoidReference', 'VehicleState']
