"""MatterSim-compatible simulator (rendering off) over vln's navigation graphs.

This is vln.mattersim under the name agents import. init() starts MatterSim v0.1's API (one agent
per Simulator, scalar newEpisode/makeAction, getState() -> SimState), initialize() the v0.2 API
(setBatchSize, lists, getState() -> list). See the README's "Python" section.
"""
import vln as _vln

Simulator = _vln.mattersim.Simulator
SimState = _vln.mattersim.SimState
ViewPoint = _vln.mattersim.ViewPoint
DataError = _vln.DataError

__all__ = ["Simulator", "SimState", "ViewPoint", "DataError"]
