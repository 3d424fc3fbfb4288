"""Error sources, one module each.  Each turns a tolerance entry into sampled scalar
parameters and virtual screws at named slots of the mechanism (see each module)."""

from screwerr.model.sources.base import Param, ScrewMap, Source, VirtualScrew, build_sources

__all__ = ["Param", "ScrewMap", "Source", "VirtualScrew", "build_sources"]
