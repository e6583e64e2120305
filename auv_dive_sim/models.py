"""The vehicle models the scenarios and campaigns know, by name (a registry)."""
from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from auv_dive_sim.diving3 import DIVING3
from auv_dive_sim.remus100 import REMUS100
from auv_dive_sim.vehicle_model import VehicleModel

__all__ = ['MODELS']

#: name -> model (:class:`~auv_dive_sim.vehicle_model.VehicleModel`)
MODELS: Mapping[str, VehicleModel] = MappingProxyType({REMUS100.name: REMUS100,
                                                      DIVING3.name: DIVING3})
