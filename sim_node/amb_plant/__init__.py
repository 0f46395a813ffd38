"""amb_plant: the AMB rotor-drop model of Zhu, Jin & Xu as a plain Python package (no ROS).

    from amb_plant import load_parameters, Plant
    params = load_parameters()                  # paper.yaml, SI inside
    plant = Plant(params, catcher="ddcb", seed=1)

Layout: ``elements`` (AMB, Hertz, contact and friction laws, each with its equation),
``model`` (state layout, compiled right-hand side, the Plant with its contact modes),
``integrate`` (embedded Runge-Kutta stepper with events), ``sensors`` (probes), ``scenario``
(levitate -> cut -> drop, metrics), ``cli`` (amb-drop). The parameters (the one YAML file and
its loader) are ``amb_params`` (package amb_common), re-exported here; the controller is
``amb_control`` (package controller_node).
"""
from . import _numba_cache  # noqa: F401  (first: keys the numba cache on the source)
from amb_params import ParameterError, Parameters, load_parameters  # re-exported: the users' entry point
from .model.plant import Plant, PlantError, Recorder

__all__ = ["ParameterError", "Parameters", "load_parameters", "Plant", "PlantError", "Recorder"]
