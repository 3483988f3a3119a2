"""Shared helpers of the Python tests: the fixture graphs as the R2R code reads them, running
the CLIs, and MatterSim simulators set up the way the reference agents set them up."""
import heapq
import json
import math
import os
import subprocess
import sys
import tempfile

import MatterSim


def fail(message):
    print("FAIL: " + message)
    sys.exit(1)


def check(condition, message):
    if not condition:
        fail(message)


def make_sim(connectivity, batch_size=None, discretized=True):
    """EnvDrop's / Speaker-Follower's simulator: rendering off, 640x480, vfov 60, discretized.
    batch_size None: the v0.1 API (init); a number: the v0.2 API (setBatchSize, initialize)."""
    sim = MatterSim.Simulator()
    sim.setRenderingEnabled(False)
    sim.setDiscretizedViewingAngles(discretized)
    sim.setCameraResolution(640, 480)
    sim.setCameraVFOV(math.radians(60))
    sim.setNavGraphPath(connectivity)
    if batch_size is None:
        sim.init()
    else:
        sim.setBatchSize(batch_size)
        sim.initialize()
    return sim


def read_graph(connectivity, scan):
    """(included viewpoint ids in file order, undirected weighted edges) as R2R's
    load_nav_graphs builds them: both ends included, unobstructed, 3-D distance."""
    with open(os.path.join(connectivity, scan + "_connectivity.json")) as f:
        records = json.load(f)
    position = {r["image_id"]: (r["pose"][3], r["pose"][7], r["pose"][11]) for r in records}
    included = [r["image_id"] for r in records if r["included"]]
    edges = {vp: {} for vp in included}
    for i, r in enumerate(records):
        for j, free in enumerate(r["unobstructed"]):
            a, b = r["image_id"], records[j]["image_id"]
            if free and r["included"] and records[j]["included"] and a != b:
                d = math.dist(position[a], position[b])
                edges[a][b] = d
                edges[b][a] = d
    return included, edges


def shortest_path(edges, start, goal):
    """Dijkstra; None when the goal is unreachable."""
    best = {start: (0.0, None)}
    queue = [(0.0, start)]
    while queue:
        d, vp = heapq.heappop(queue)
        if vp == goal:
            path = [goal]
            while best[path[-1]][1] is not None:
                path.append(best[path[-1]][1])
            return path[::-1]
        if d > best[vp][0]:
            continue
        for nxt, w in edges[vp].items():
            if nxt not in best or d + w < best[nxt][0]:
                best[nxt] = (d + w, vp)
                heapq.heappush(queue, (d + w, nxt))
    return None


def run_cli(args):
    """Runs a CLI; returns (exit code, stdout, stderr)."""
    proc = subprocess.run(args, capture_output=True, text=True)
    return proc.returncode, proc.stdout, proc.stderr


def run_json_cli(binary, subcommand, connectivity, payload, *flags):
    """vln_sim replay|candidates on `payload` (written as JSON); returns the parsed output."""
    with tempfile.TemporaryDirectory() as tmp:
        src, out = os.path.join(tmp, "in.json"), os.path.join(tmp, "out.json")
        with open(src, "w") as f:
            json.dump(payload, f)
        code, _, err = run_cli([binary, subcommand, "--connectivity", connectivity,
                                "--input", src, "--output", out, *flags])
        check(code == 0, "%s %s failed (%d): %s" % (binary, subcommand, code, err))
        with open(out) as f:
            return json.load(f)


def viewpoint_dict(v):
    return {"viewpointId": v.viewpointId, "ix": v.ix, "x": v.x, "y": v.y, "z": v.z,
            "rel_heading": v.rel_heading, "rel_elevation": v.rel_elevation,
            "rel_distance": v.rel_distance}


def state_dict(state):
    """A MatterSim state in vln_sim replay's JSON field names."""
    return {"scanId": state.scanId, "step": state.step, "viewIndex": state.viewIndex,
            "heading": state.heading, "elevation": state.elevation,
            "location": viewpoint_dict(state.location),
            "navigableLocations": [viewpoint_dict(v) for v in state.navigableLocations]}
