"""
The diving laws and their registry.

Each law is one module of this package declaring ``LAW_SPECS`` (a
:class:`~auv_dive_control.laws.spec.LawSpec`: name, parameters with defaults, initial
state, the explicit-state ``step`` written once over the array backend, internal names)
plus one params file ``config/controller_<name>.yaml``; see ``doc/adding-a-law.md``.

* :func:`law_names`, :func:`schema`, :func:`defaults`, :func:`validate`: the registry.
* :func:`make_controller` (one vehicle) and :func:`make_batch_controller` (n vehicles):
  both run the law's one step function.
* :func:`update_params`: a live, validated parameter change.
"""
from auv_dive_control.laws.facade import (BatchController, Controller, ControllerSnapshot,
                                          ScalarController, make_batch_controller,
                                          make_controller, update_params)
from auv_dive_control.laws.registry import (DEFAULT_LAW, defaults, law_names, law_spec,
                                            params_file, refresh, schema, validate)
from auv_dive_control.laws.spec import (ControllerParams, LawInputs, LawSpec, ParamSpec,
                                        flatten)

__all__ = ['BatchController', 'Controller', 'ControllerSnapshot', 'ScalarController',
           'make_batch_controller', 'make_controller', 'update_params', 'DEFAULT_LAW',
           'defaults', 'law_names', 'law_spec', 'params_file', 'refresh', 'schema',
           'validate', 'ControllerParams', 'LawInputs', 'LawSpec', 'ParamSpec', 'flatten']
