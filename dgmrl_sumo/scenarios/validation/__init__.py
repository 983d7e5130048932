"""Validation of SUMO networks and route files before SUMO sees them.

SUMO can segfault on a broken net and libsumo only reports ``TraCIException('Process Error')``,
so every user file is checked here first and a problem becomes one line ``FILE: reason``
(a ``UserInputError``).

Submodules:
    xml_reader  safe streaming XML reading (no DTDs, no entities) and the one-line errors
    vocabulary  SUMO's words (vehicle classes, junction types, depart keywords...), read from its XSDs
    schema      value parsers and the declarative attribute rules, one table per element
    net         network checks: the rules, then cross-references, request matrices, lane lengths
    routes      route file checks: the rules, then id references and route connectivity

Scenario catalogues and the `validate` command are in `dgmrl_sumo.scenarios.check`.
"""
from dgmrl_sumo.scenarios.validation.net import EdgeInfo, NetInfo, validate_net
from dgmrl_sumo.scenarios.validation.routes import RoutesInfo, check_route_edges, validate_routes

__all__ = ["EdgeInfo", "NetInfo", "RoutesInfo", "check_route_edges", "validate_net", "validate_routes"]
