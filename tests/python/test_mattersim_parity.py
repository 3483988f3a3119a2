"""MatterSim module vs the CLIs on the same inputs. Written the way the reference code drives the
simulator (reference digest 1.6, 6.1): EnvDrop's make_candidate (a separate simulator sweeping
the 36 views with makeAction(0, 1.0, 1.0 | 0), results buffered per viewpoint) and its
make_equiv_action (up/down to the row, turn right to the view, move by index) along every
shortest path of the fixture graphs. Every state must equal `vln_sim replay` on the same actions,
every candidate list `vln_sim candidates` on the same views; the v0.2 batched API must give the
v0.1 states; a walk with continuous viewing angles must equal `vln_sim replay --continuous`.

usage: test_mattersim_parity.py [--scans N --starts K --goals G] VLN_SIM CONNECTIVITY_DIR [...]
  --scans N, --starts K, --goals G: only the first N scans of scans.txt, the first K start
  viewpoints of each and the first G goals of each start, for the real Matterport3D graphs; a
  missing directory skips (exit 77).
"""
import argparse
import math
import os
import sys

import vln
from support import (check, make_sim, read_graph, run_json_cli, shortest_path, state_dict)

UP, DOWN, RIGHT = (0, 0, 1), (0, 0, -1), (0, 1, 0)


def loc_distance(loc):
    return math.sqrt(loc.rel_heading ** 2 + loc.rel_elevation ** 2)


class EnvDropCandidates:
    """make_candidate with its buffered_state_dict; every sweep is recorded for the replay."""

    def __init__(self, connectivity):
        self.sim = make_sim(connectivity)
        self.buffer = {}
        self.sweeps = []  # (episode for vln_sim replay, the states seen)
        self.pow_cases = 0  # angles where x ** 2 (C pow) != x * x: the distance must follow **

    def sweep(self, scan, viewpoint, base_heading):
        episode = {"scanId": scan, "viewpointId": viewpoint, "heading": 0,
                   "elevation": math.radians(-30), "actions": []}
        states, found = [], {}
        for ix in range(36):
            if ix == 0:
                self.sim.newEpisode(scan, viewpoint, 0, math.radians(-30))
            else:
                action = [0, 1.0, 1.0] if ix % 12 == 0 else [0, 1.0, 0]
                self.sim.makeAction(*action)
                episode["actions"].append(action)
            state = self.sim.getState()
            states.append(state_dict(state))
            check(state.viewIndex == ix, "sweep view %d is at view %d" % (ix, state.viewIndex))
            heading = state.heading - base_heading
            for j, loc in enumerate(state.navigableLocations[1:]):
                distance = loc_distance(loc)
                self.pow_cases += any(x ** 2 != x * x for x in (loc.rel_heading,
                                                                 loc.rel_elevation))
                if loc.viewpointId not in found or distance < found[loc.viewpointId]["distance"]:
                    found[loc.viewpointId] = {
                        "viewpointId": loc.viewpointId, "pointId": ix, "idx": j + 1,
                        "heading": heading + loc.rel_heading,
                        "elevation": state.elevation + loc.rel_elevation,
                        "normalized_heading": state.heading + loc.rel_heading,
                        "distance": distance}
        self.sweeps.append((episode, states))
        return list(found.values())

    def __call__(self, scan, viewpoint, view_id):
        """(candidates, first visit?) for an agent at viewpoint looking at view_id."""
        base_heading = (view_id % 12) * math.radians(30)
        key = scan + "_" + viewpoint
        if key not in self.buffer:
            candidates = self.sweep(scan, viewpoint, base_heading)
            self.buffer[key] = [dict(c) for c in candidates]
            return candidates, True
        cached = []
        for c in self.buffer[key]:
            c = dict(c)
            c["heading"] = c["normalized_heading"] - base_heading
            cached.append(c)
        return cached, False


class Recorder:
    """One v0.1 simulator whose calls are written down as a vln_sim replay episode."""

    def __init__(self, sim):
        self.sim = sim
        self.episodes = []

    def new_episode(self, scan, viewpoint, heading, elevation):
        self.sim.newEpisode(scan, viewpoint, heading, elevation)
        self.episodes.append(({"scanId": scan, "viewpointId": viewpoint, "heading": heading,
                               "elevation": elevation, "actions": []},
                              [state_dict(self.sim.getState())]))

    def act(self, index, heading, elevation):
        self.sim.makeAction(index, heading, elevation)
        episode, states = self.episodes[-1]
        episode["actions"].append([index, heading, elevation])
        states.append(state_dict(self.sim.getState()))


def move_to(recorder, candidate):
    """EnvDrop's make_equiv_action for one agent."""
    sim = recorder.sim
    level, target_level = sim.getState().viewIndex // 12, candidate["pointId"] // 12
    while level < target_level:
        recorder.act(*UP)
        level += 1
    while level > target_level:
        recorder.act(*DOWN)
        level -= 1
    while sim.getState().viewIndex != candidate["pointId"]:
        recorder.act(*RIGHT)
    shown = sim.getState().navigableLocations[candidate["idx"]].viewpointId
    check(shown == candidate["viewpointId"],
          "candidate %s is %s in view %d" % (candidate["viewpointId"], shown, candidate["pointId"]))
    recorder.act(candidate["idx"], 0, 0)


def walk_shortest_paths(connectivity, scan, make_candidate, recorder, queries, starts, goals):
    included, edges = read_graph(connectivity, scan)
    walked = 0
    for s, start in enumerate(included[:starts]):
        for goal in [vp for vp in included if vp != start][:goals]:
            path = shortest_path(edges, start, goal)
            if path is None:
                continue
            recorder.new_episode(scan, start, (0.7 * s + 0.3 * len(path)) % (2 * math.pi), 0)
            for nxt in path[1:]:
                state = recorder.sim.getState()
                candidates, first = make_candidate(scan, state.location.viewpointId,
                                                   state.viewIndex)
                queries.append(({"scanId": scan, "viewpointId": state.location.viewpointId,
                                 "viewIndex": state.viewIndex}, candidates, first))
                target = [c for c in candidates if c["viewpointId"] == nxt]
                if not target:  # e.g. straight above: never navigable (reference digest 1.5)
                    break
                move_to(recorder, target[0])
            walked += 1
    return walked


def compare_states(name, recorded, replayed):
    check(len(recorded) == len(replayed), "%s: %d episodes, vln_sim replay gave %d"
          % (name, len(recorded), len(replayed)))
    steps = 0
    for e, ((episode, states), out) in enumerate(zip(recorded, replayed)):
        check(out["states"] == states,
              "%s episode %d (%s from %s): MatterSim states differ from vln_sim replay\n"
              "python: %s\nvln_sim: %s" % (name, e, episode["scanId"], episode["viewpointId"],
                                           states, out["states"]))
        steps += len(states)
    return steps


def compare_candidates(queries, listed):
    exact_keys = ("viewpointId", "pointId", "idx", "elevation", "normalized_heading")
    for (query, python, first), out in zip(queries, listed):
        cli = out["candidates"]
        check(len(python) == len(cli), "%s: %d candidates, vln_sim %d" % (query, len(python),
                                                                          len(cli)))
        for p, c in zip(python, cli):
            for key in exact_keys:
                check(p[key] == c[key], "%s %s: %s %r != %r" % (query, p["viewpointId"], key,
                                                                p[key], c[key]))
            # vln_sim gives EnvDrop's buffered form (normalized_heading - base) on every visit;
            # the first visit's (state.heading - base) + rel_heading may differ in the last bit.
            tolerance = 1e-12 if first else 0.0
            check(abs(p["heading"] - c["heading"]) <= tolerance,
                  "%s %s: heading %r != %r" % (query, p["viewpointId"], p["heading"],
                                               c["heading"]))
            if first:
                check(p["distance"] == c["distance"], "%s: distance %r != %r"
                      % (query, p["distance"], c["distance"]))


def check_batched(connectivity, sweeps):
    """The v0.2 API: every sweep at once in one batch gives the v0.1 states."""
    n = len(sweeps)
    sim = make_sim(connectivity, batch_size=n)
    sim.newEpisode([e["scanId"] for e, _ in sweeps], [e["viewpointId"] for e, _ in sweeps],
                   [0.0] * n, [math.radians(-30)] * n)
    for step in range(36):
        if step > 0:
            elevation = 1.0 if step % 12 == 0 else 0.0
            sim.makeAction([0] * n, [1.0] * n, [elevation] * n)
        states = sim.getState()
        check(isinstance(states, list) and len(states) == n, "v0.2 getState() is not a list of %d"
              % n)
        for i, (_, recorded) in enumerate(sweeps):
            check(state_dict(states[i]) == recorded[step],
                  "v0.2 batch item %d step %d differs from v0.1" % (i, step))


def check_continuous(vln_sim, connectivity, scans):
    """Continuous viewing angles (setDiscretizedViewingAngles(False)): a walk that turns by
    arbitrary angles and moves when it can equals vln_sim replay --continuous."""
    recorder = Recorder(make_sim(connectivity, discretized=False))
    for scan in scans:
        for k, start in enumerate(read_graph(connectivity, scan)[0][:20]):
            recorder.new_episode(scan, start, 0.37 * k, 0.05 * (k % 3) - 0.05)
            for step in range(12):
                state = recorder.sim.getState()
                move = 1 if len(state.navigableLocations) > 1 and step % 3 == 2 else 0
                recorder.act(move, 0.45 if step % 4 else -1.3, 0.6 if step % 5 == 4 else -0.2)
    replayed = run_json_cli(vln_sim, "replay", connectivity,
                            [e for e, _ in recorder.episodes], "--continuous")
    return compare_states("continuous", recorder.episodes, replayed)


def main(vln_sim, connectivity_dirs, max_scans=None, starts=None, goals=None):
    for connectivity in connectivity_dirs:
        if not os.path.isdir(connectivity):
            print("SKIPPED: %s is absent" % connectivity)
            sys.exit(77)
        with open(os.path.join(connectivity, "scans.txt")) as f:
            scans = f.read().split()[:max_scans]
        make_candidate = EnvDropCandidates(connectivity)
        recorder = Recorder(make_sim(connectivity))
        queries = []
        walked = sum(walk_shortest_paths(connectivity, scan, make_candidate, recorder, queries,
                                         starts, goals) for scan in scans)
        check(walked > 0 and queries, "%s: no shortest path was walked" % connectivity)
        steps = compare_states("shortest paths", recorder.episodes,
                               run_json_cli(vln_sim, "replay", connectivity,
                                            [e for e, _ in recorder.episodes]))
        steps += compare_states("36-view sweeps", make_candidate.sweeps,
                                run_json_cli(vln_sim, "replay", connectivity,
                                             [e for e, _ in make_candidate.sweeps]))
        cli_lists = run_json_cli(vln_sim, "candidates", connectivity, [q for q, _, _ in queries])
        compare_candidates(queries, cli_lists)
        module_lists = vln.Panorama(connectivity).candidate_lists([q for q, _, _ in queries])
        check(module_lists == cli_lists, "vln.Panorama.candidate_lists != vln_sim candidates")
        check_batched(connectivity, make_candidate.sweeps)
        steps += check_continuous(vln_sim, connectivity, scans)
        print("%s: %d shortest-path episodes, %d states, %d candidate lists (%d angles where "
              "x ** 2 != x * x): same as vln_sim" % (connectivity, walked, steps, len(queries),
                                                     make_candidate.pow_cases))


if __name__ == "__main__":
    parser = argparse.ArgumentParser(usage=__doc__)
    parser.add_argument("--scans", type=int, default=None)
    parser.add_argument("--starts", type=int, default=None)
    parser.add_argument("--goals", type=int, default=None)
    parser.add_argument("vln_sim")
    parser.add_argument("connectivity", nargs="+")
    args = parser.parse_args()
    main(args.vln_sim, args.connectivity, args.scans, args.starts, args.goals)
