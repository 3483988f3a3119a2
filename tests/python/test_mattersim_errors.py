"""MatterSim module: error paths raise Python exceptions with vln's messages (never a crash),
the generation is chosen by init() / initialize(), states are snapshots, setDatasetPath and
preloading work.

usage: test_mattersim_errors.py GRAPH_FIXTURE_DIR DATASET_DIR
"""
import math
import sys

import numpy as np

import MatterSim
import vln
from support import check, fail, make_sim


def raises(kind, call, *needles):
    """call() must raise `kind` whose message contains every needle; returns the exception."""
    try:
        call()
    except kind as error:
        for needle in needles:
            check(needle in str(error), "%s message %r lacks %r" % (kind.__name__, str(error),
                                                                     needle))
        return error
    except Exception as error:  # noqa: BLE001 - the wrong kind is the failure we report
        fail("expected %s, got %s: %s" % (kind.__name__, type(error).__name__, error))
    fail("expected %s (%s), nothing was raised" % (kind.__name__, needles))


def configured(connectivity, rendering=False):
    sim = MatterSim.Simulator()
    sim.setRenderingEnabled(rendering)
    sim.setDiscretizedViewingAngles(True)
    sim.setCameraResolution(640, 480)
    sim.setCameraVFOV(math.radians(60))
    sim.setNavGraphPath(connectivity)
    return sim


def check_data_errors(graphs):
    sim = make_sim(graphs)
    error = raises(vln.DataError, lambda: sim.newEpisode("nope", "a0", 0, 0), "unknown scan 'nope'")
    check(error.field == "scanId", "DataError.field is %r" % error.field)
    check(isinstance(error, ValueError) and isinstance(error, RuntimeError),
          "vln.DataError is not both a ValueError and a RuntimeError")
    raises(vln.DataError, lambda: sim.newEpisode("six", "zz", 0, 0), "unknown viewpoint 'zz'")
    raises(vln.DataError, lambda: sim.newEpisode("six", "a5", 0, 0), "excluded")
    raises(vln.DataError, lambda: sim.newEpisode("six", "a0", float("nan"), 0), "finite")
    raises(RuntimeError, lambda: sim.makeAction(0, 0, 0), "newEpisode must be called")
    sim.newEpisode("six", "a0", 0, 0)
    raises(vln.DataError, lambda: sim.makeAction(7, 0, 0), "invalid action index 7")
    raises(vln.DataError, lambda: sim.makeAction(-1, 0, 0), "index")
    check(sim.getState().step == 0, "a rejected action changed the state")
    raises(TypeError, lambda: sim.makeAction(1.5, 0, 0), "argument 'index'", "int", "float")
    raises(TypeError, lambda: sim.newEpisode("six", 3, 0, 0), "argument 'viewpointId'")
    batch = make_sim(graphs, batch_size=2)
    raises(vln.DataError, lambda: batch.newEpisode(["six"], ["a0"], [0], [0]), "batch size")
    raises(vln.DataError, lambda: make_sim("/nonexistent/graphs"), "/nonexistent/graphs")
    raises(vln.DataError, lambda: MatterSim.Simulator().setBatchSize(0), "expected 1 to")
    raises(TypeError, lambda: MatterSim.Simulator().setBatchSize(2 ** 40), "argument 'size'",
           "out of range")
    raises(TypeError, lambda: sim.makeAction(2 ** 40, 0, 0), "argument 'index'", "out of range")
    raises(TypeError, lambda: sim.makeAction(-2 ** 31 - 1, 0, 0), "out of range")
    v02 = make_sim(graphs, batch_size=1)
    v02.newEpisode(["six"], ["a0"], [0], [0])
    raises(TypeError, lambda: v02.makeAction([2 ** 40], [0], [0]), "argument 'index[0]'",
           "out of range")


def check_setters_validate_when_called():
    sim = MatterSim.Simulator()
    raises(vln.DataError, lambda: sim.setCameraResolution(-1, 480), "setCameraResolution",
           "-1 x 480")
    raises(vln.DataError, lambda: sim.setCameraResolution(640, 0), "> 0 pixels")
    raises(vln.DataError, lambda: sim.setCameraVFOV(float("nan")), "setCameraVFOV", "nan")
    raises(vln.DataError, lambda: sim.setCameraVFOV(4.0), "(0, pi)")
    raises(TypeError, lambda: sim.setCameraResolution(640.5, 480), "argument 'width'")
    # MatterSim's own contract for elevation limits: False, the limits unchanged.
    check(sim.setElevationLimits(-0.5, 0.5) is True, "valid elevation limits refused")
    check(sim.setElevationLimits(0.5, 1.0) is False, "invalid elevation limits accepted")


def check_numpy_scalars(graphs):
    """MatterSim's binding converts numpy scalars and 0-d arrays through __index__/__float__."""
    v01 = make_sim(graphs)
    v01.newEpisode("six", "a0", np.array(0.0), np.float64(0))
    v01.makeAction(np.array(1), np.array(0.0), np.int64(0))
    check(v01.getState().step == 1, "makeAction with 0-d arrays did not act")
    raises(TypeError, lambda: v01.makeAction(np.array(1.0), 0, 0), "argument 'index'")
    v02 = make_sim(graphs, batch_size=2)
    v02.newEpisode(["six", "six"], ["a0", "a0"], np.zeros(2), [np.array(0.0), 0])
    v02.makeAction(np.array([1, 0]), [np.array(0.0), 0.0], [0, np.int64(0)])
    check([s.step for s in v02.getState()] == [1, 1], "list form with numpy values did not act")


class MinstdRand0:
    """libstdc++'s std::default_random_engine (minstd_rand0: x <- 16807 x mod (2^31 - 1)) and
    the two distributions MatterSim draws from, written from the C++ standard's definitions."""
    MODULUS, LOW = 2 ** 31 - 1, 1

    def __init__(self, seed=1):
        self.x = seed % self.MODULUS or 1

    def __call__(self):
        self.x = self.x * 16807 % self.MODULUS
        return self.x

    def canonical(self):  # generate_canonical<double, 53>: two draws of a 31-bit engine
        r = float(self.MODULUS - 1 - self.LOW + 1)
        total = (self() - self.LOW) + (self() - self.LOW) * r
        value = total / (r * r)
        return value if value < 1.0 else math.nextafter(1.0, 0.0)

    def uniform_real(self, a, b):
        return a + (b - a) * self.canonical()

    def uniform_int(self, a, b):  # libstdc++'s downscaling with rejection
        engine_range = self.MODULUS - 1 - self.LOW
        wanted = b - a + 1
        scaling = engine_range // wanted
        past = wanted * scaling
        while True:
            value = self() - self.LOW
            if value < past:
                return a + value // scaling


def check_random_episode(graphs):
    """newRandomEpisode as MatterSim HEAD draws it: viewpoints from the process's NavGraph
    generator (seed 1 unless setSeed; uniform over the records, then on to the next included
    one), headings from a generator made afresh for each call; elevation 0."""
    import json
    import os
    with open(os.path.join(graphs, "six_connectivity.json")) as f:
        records = json.load(f)
    sim = make_sim(graphs, batch_size=4, discretized=False)  # headings kept as drawn
    viewpoints = MinstdRand0(1)
    expected = []
    for _ in range(2):
        sim.newRandomEpisode(["six"] * 4)
        headings = MinstdRand0()
        for state in sim.getState():
            ix = viewpoints.uniform_int(0, len(records) - 1)
            while not records[ix]["included"]:
                ix = (ix + 1) % len(records)
            heading = headings.uniform_real(0.0, 2 * math.pi)
            expected.append((records[ix]["image_id"], heading))
            check(state.location.viewpointId == records[ix]["image_id"],
                  "newRandomEpisode viewpoint %s, MatterSim's %s" % (state.location.viewpointId,
                                                                     records[ix]["image_id"]))
            check(state.heading == heading and state.elevation == 0.0 and state.step == 0,
                  "newRandomEpisode heading %r, MatterSim's %r" % (state.heading, heading))
    check(len({vp for vp, _ in expected}) > 1, "every random start is the same viewpoint")
    raises(TypeError, lambda: make_sim(graphs).newRandomEpisode(["six"]), "v0.2")


def check_generations(graphs):
    v01 = make_sim(graphs)
    raises(TypeError, lambda: v01.newEpisode(["six"], ["a0"], [0], [0]), "init()", "v0.1",
           "initialize()")
    v02 = make_sim(graphs, batch_size=1)
    raises(TypeError, lambda: v02.newEpisode("six", "a0", 0, 0), "initialize()", "v0.2", "lists")
    v02.newEpisode(["six"], ["a0"], [0], [0])
    raises(TypeError, lambda: v02.makeAction(1, 0, 0), "lists")
    check(isinstance(v02.getState(), list) and v02.getState()[0].scanId == "six",
          "v0.2 getState() is not a list of states")
    v01.newEpisode("six", "a0", 0, 0)
    check(isinstance(v01.getState(), MatterSim.SimState), "v0.1 getState() is not a SimState")
    raises(RuntimeError, lambda: MatterSim.Simulator().getState(), "init()", "initialize()")
    raises(RuntimeError, lambda: v01.setCameraVFOV(1.0), "before init()")
    raises(RuntimeError, v01.init, "already")
    two = configured(graphs)
    two.setBatchSize(2)
    raises(ValueError, two.init, "setBatchSize(2)", "initialize()")


def check_unsupported(graphs):
    raises(RuntimeError, configured(graphs, rendering=True).init, "setRenderingEnabled(False)")
    depth = configured(graphs)
    depth.setDepthEnabled(True)
    raises(RuntimeError, depth.initialize, "setDepthEnabled(False)")
    free = configured(graphs)
    free.setRestrictedNavigation(False)
    raises(RuntimeError, free.init, "setRestrictedNavigation(False)")


def check_states(graphs, dataset):
    sim = make_sim(graphs)
    sim.newEpisode("six", "a0", 0, 0)
    before = sim.getState()
    sim.makeAction(1, 0, 0)
    after = sim.getState()
    check(before.step == 0 and before.location.viewpointId == "a0",
          "a kept state changed under makeAction")
    check(after.step == 1 and after.location.viewpointId == before.navigableLocations[1].viewpointId,
          "makeAction(1) did not move to navigableLocations[1]")
    loc = after.location
    check(loc.point == (loc.x, loc.y, loc.z), "location.point is not (x, y, z)")
    check(loc.rel_heading == loc.rel_elevation == loc.rel_distance == 0.0, "location rel_* != 0")
    check(after.rgb.shape == (0, 0, 3), "rgb is not empty")
    from_dataset = MatterSim.Simulator()
    from_dataset.setRenderingEnabled(False)
    from_dataset.setDiscretizedViewingAngles(True)
    from_dataset.setDatasetPath(dataset)
    from_dataset.setPreloadingEnabled(True)
    from_dataset.init()
    from_dataset.newEpisode("line", "vpA", math.pi / 2, 0)
    check(from_dataset.getState().location.viewpointId == "vpA", "setDatasetPath: wrong start")
    continuous = configured(graphs)
    continuous.setDiscretizedViewingAngles(False)
    continuous.init()
    continuous.newEpisode("six", "a0", 0.25, 0.1)
    state = continuous.getState()
    check(state.heading == 0.25 and state.elevation == 0.1 and state.viewIndex == 0,
          "continuous mode does not keep the angles")


def main(graphs, dataset):
    check_data_errors(graphs)
    check_generations(graphs)
    check_unsupported(graphs)
    check_states(graphs, dataset)
    check_setters_validate_when_called()
    check_numpy_scalars(graphs)
    check_random_episode(graphs)
    print("MatterSim error paths and API generations: ok")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
