"""A diagram with its subdiagrams opened, read by the compile as one flat diagram.

Part of the compiled backend (:mod:`sgo_drake.diagrams.compiled`).
"""

from __future__ import annotations

from pydrake.systems.framework import Diagram


class FlatView:
    """A diagram with its subdiagrams opened: its leaves, and every wire resolved from leaf
    output to leaf input through the subdiagrams' exported ports. The compile fuses across
    subdiagram boundaries (the rig block and the laws around it become one set of
    expressions) and builds one flat copy; the source systems keep their identity, so the
    maps from source to copy are unchanged."""

    def __init__(self, diagram):
        self.diagram = diagram
        self.leaves, self.paths, self._wires = [], {}, {}
        self._open(diagram, "")

    def _open(self, diagram, prefix: str) -> None:
        for system in diagram.GetSystems():
            if isinstance(system, Diagram):
                self._open(system, f"{prefix}{system.get_name()}/")
            else:
                self.leaves.append(system)
                self.paths[id(system)] = prefix + system.get_name()
        for (sink, i), (source, j) in diagram.connection_map().items():
            leaf, k = self._leaf_output(source, int(j))
            for s, m in self._leaf_inputs(sink, int(i)):
                self._wires[(s, m)] = (leaf, k)

    @staticmethod
    def _leaf_output(system, j: int):
        while isinstance(system, Diagram):
            system, j = system.get_output_port_locator(system.get_output_port(j).get_index())
            j = int(j)
        return system, j

    @classmethod
    def _leaf_inputs(cls, system, i: int) -> list:
        if not isinstance(system, Diagram):
            return [(system, i)]
        return [leaf for sub, k in system.GetInputPortLocators(
            system.get_input_port(i).get_index()) for leaf in cls._leaf_inputs(sub, int(k))]

    # -- the Diagram methods the compile reads -----------------------------------------
    def GetSystems(self):
        return list(self.leaves)

    def connection_map(self):
        return dict(self._wires)

    def get_name(self):
        return self.diagram.get_name()

    def num_input_ports(self):
        return self.diagram.num_input_ports()

    def get_input_port(self, k):
        return self.diagram.get_input_port(k)

    def GetInputPortLocators(self, index):
        return self._leaf_inputs(self.diagram, int(index))

    def num_output_ports(self):
        return self.diagram.num_output_ports()

    def get_output_port(self, k):
        return self.diagram.get_output_port(k)

    def get_output_port_locator(self, index):
        return self._leaf_output(self.diagram, int(index))
