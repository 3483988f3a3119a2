"""Shared plumbing for the PyTorch-eager re-implementations of our agents' training steps.

This is NOT the reference code (MatterSim Seq2Seq, Speaker-Follower, EnvDrop): it is written
from the reference digest (docs: /work/shared/reference/reference_implementations.md) and from
our own C++ (src/sim, src/graph, src/data), in the plain Python style the reference code bases
use: a Python simulator/environment loop, per-step Python candidate building, nn modules.

Contents (names are kept stable; other bench/python modules import them):
  load_recipe(path, sets)       recipe JSON + `--set a.b=<json>` overrides
  recipe_get(recipe, key)       a recipe value with vln_train's schema default
  World(data_dir, feature_dim)  episodes, connectivity graphs, navigable tables, shortest paths,
                                deterministic random features
  Vocab(episodes, min_count, max_length)
  Simulator                     MatterSim's discretized semantics (makeAction, navigable list)
  LowLevelEnv                   Seq2Seq's batch (current view feature, low-level teacher)
  PanoramicEnv                  EnvDrop's panoramic batch (candidates + STOP last)
  SpeakerFollowerEnv            Speaker-Follower's panoramic batch ([STOP] + sorted candidates)
  Batcher(n, batch_size, seed)  shuffled epochs
  measure(step_fn, warmup, iters)
  add_common_args(parser), init_runtime(args)
"""

import heapq
import json
import math
import os
import random
import resource
import statistics
import sys
import time
import zlib

import numpy as np
import torch

# ---- constants (src/sim, include/vln/sim) ---------------------------------------------------

VIEW_COUNT = 36
HEADING_COUNT = 12
HEADING_INCREMENT = math.pi * 2.0 / HEADING_COUNT  # MatterSim M_PI*2.0/headingCount
ELEVATION_INCREMENT = math.pi / 6.0
RADIANS_30 = math.radians(30)
ANGLE_FEATURE_SIZE = 128  # EnvDrop angle feature (kAngleFeatureSize)
SF_LOC_EMBEDDING_SIZE = 128  # Speaker-Follower 4 x 32 loc embedding (kSfLocEmbeddingSize)
# SimConfig defaults: 640x480, vfov 60 degrees -> the navigable test uses cos(hfov / 2).
COS_HALF_HFOV = math.cos(math.radians(60.0) * 640 / 480 / 2.0)

# Seq2Seq low-level actions (MatterSim tasks/R2R/agent.py order).
LEFT, RIGHT, UP, DOWN, FORWARD, END, START, IGNORE = range(8)
ACTION_TUPLES = {
    LEFT: (0, -1, 0),
    RIGHT: (0, 1, 0),
    UP: (0, 0, 1),
    DOWN: (0, 0, -1),
    FORWARD: (1, 0, 0),
    END: (0, 0, 0),
}

# vln_train's schema defaults for the keys the steps read (`vln_train --schema`).
RECIPE_DEFAULTS = {
    "agent.kind": "seq2seq",
    "data.dir": "data/synthetic_r2r",
    "data.features": "",
    "tokenizer.kind": "word",
    "tokenizer.min_count": 5,
    "tokenizer.max_length": 80,
    "model.word_embedding": 256,
    "model.action_embedding": 32,
    "model.hidden": 512,
    "model.dropout": 0.5,
    "model.feature_dropout": 0.3,
    "model.visual_projection": 0,
    "model.subout": "max",
    "causal.enabled": False,
    "train.feedback": "teacher",
    "train.ml_weight": 0.2,
    "train.grad_clip": 0.0,
    "train.optimizer": "adam",
    "train.momentum": 0.0,
    "train.lr": 0.0001,
    "train.lr_schedule": "constant",
    "train.weight_decay": 0.0005,
    "train.batch_size": 100,
    "train.iters": 5000,
    "train.max_episode_len": 20,
    "train.seed": 1,
    "train.threads": 1,
}


# How the eager steps compute the (mathematically identical) network: bench.style picks a
# profile, bench.<option> overrides one option.
#  "matched" (default): the formulations our C++ uses, so that only the implementation differs:
#     encoder "cell"        an LSTMCell stepped over the padded batch, rows frozen after their end
#     speaker_decoder "sequence"  only the word LSTM's recurrence stepped; attention, projection
#                           and the loss over all positions at once
#     attention "rewritten" the visual attention and the candidate scoring without projecting
#                           every row ((W r + b) . q = r . (W^T q) + b . q)
#  "reference": the references' formulations: nn.LSTM over pack_padded_sequence (its CPU
#     backward in torch 1.13 fills a whole-input gradient per step), the speaker's word-by-word
#     decoder call, every panorama row and candidate projected to 256 dimensions.
STYLES = {
    "matched": {"encoder": "cell", "speaker_decoder": "sequence", "attention": "rewritten"},
    "reference": {"encoder": "packed", "speaker_decoder": "step", "attention": "projected"},
}
STYLE_CHOICES = {
    "encoder": ("cell", "packed"),
    "speaker_decoder": ("sequence", "step"),
    "attention": ("rewritten", "projected"),
}


def bench_option(recipe, name):
    """The value of bench.<name>: explicit, else the bench.style profile's (default matched)."""
    bench = recipe.get("bench", {}) if isinstance(recipe.get("bench"), dict) else {}
    style = bench.get("style", "matched")
    if style not in STYLES:
        raise InputError("bench.style: expected one of %s, got %r" % (", ".join(STYLES), style))
    value = bench.get(name, STYLES[style][name])
    if value not in STYLE_CHOICES[name]:
        raise InputError("bench.%s: expected one of %s, got %r"
                         % (name, ", ".join(STYLE_CHOICES[name]), value))
    return value


class InputError(Exception):
    """Bad input (a missing or malformed file): train_step.py exits 2 with its message."""


def refuse_unsupported(recipe, module):
    """The recipe options no re-implementation has: InputError naming the key and the module."""
    if recipe_get(recipe, "causal.enabled"):
        raise InputError("bench/python/%s: causal.enabled is not re-implemented (the benchmark "
                         "uses the module-off recipes)" % module)
    if int(recipe_get(recipe, "model.visual_projection") or 0) > 0:
        raise InputError("bench/python/%s: model.visual_projection is not re-implemented"
                         % module)


def closest_candidates(g, ix, views):
    """MatterSim's panoramic sweep: for each (view, absolute view index) of `views`, the
    navigable viewpoints seen from ix, each kept at the view where it is angularly closest.
    Yields (candidate dict, view, k, relative heading, relative elevation, distance) whenever a
    candidate is found at a closer view, in sweep order; the caller fills in its fields."""
    found = {}
    order = []
    for view, abs_view in views:
        nav = g.navigable(ix, abs_view)
        for k in range(1, len(nav)):
            j, rh, re_, rd = nav[k]
            distance = math.sqrt(rh ** 2 + re_ ** 2)
            c = found.get(j)
            if c is not None and not distance < c["angular_distance"]:
                continue
            if c is None:
                c = {"ix": j, "viewpointId": g.ids[j]}
                found[j] = c
                order.append(c)
            c["angular_distance"] = distance
            yield order, c, view, abs_view, k, rh, re_, rd


def log(*parts):
    print(*parts, file=sys.stderr, flush=True)


# ---- recipes ---------------------------------------------------------------------------------

def load_recipe(path, sets=()):
    """The recipe JSON with `a.b=<json value>` overrides applied (a value that is not JSON is
    taken as a string, as vln_train's --set does for bare words)."""
    if not os.path.isfile(path):
        raise InputError("%s: recipe file not found" % path)
    try:
        with open(path) as f:
            recipe = json.load(f)
    except ValueError as e:
        raise InputError("%s: not valid JSON (%s)" % (path, e))
    for item in sets or ():
        if "=" not in item:
            raise InputError("--set %s: expected key=value" % item)
        key, text = item.split("=", 1)
        try:
            value = json.loads(text)
        except ValueError:
            value = text
        node = recipe
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = value
    return recipe


def recipe_get(recipe, key, default=None):
    node = recipe
    for p in key.split("."):
        if not isinstance(node, dict) or p not in node:
            return RECIPE_DEFAULTS.get(key, default) if default is None else default
        node = node[p]
    return node


# ---- world -------------------------------------------------------------------------------------

class ScanGraph:
    """One scan's connectivity (MatterSim format) with lazily computed navigable tables and
    Dijkstra rows."""

    def __init__(self, scan, records, source):
        self.scan = scan
        self.source = source
        self.ids = [r["image_id"] for r in records]
        self.index = {vp: i for i, vp in enumerate(self.ids)}
        n = len(records)
        pose = np.array([r["pose"] for r in records], dtype=np.float64)
        self.pos = pose[:, [3, 7, 11]]  # x, y, z (z up)
        self.pos_f = self.pos.astype(np.float32)  # MatterSim reads poses as float
        self.included = np.array([bool(r["included"]) for r in records])
        self.unobstructed = np.array([r["unobstructed"] for r in records], dtype=bool)
        # Undirected edge when both ends are included and either record marks it unobstructed
        # (networkx add_edge in R2R's load_nav_graphs); the simulator reads each record's own row.
        edge = self.unobstructed & self.included[:, None] & self.included[None, :]
        np.fill_diagonal(edge, False)
        edge = edge | edge.T
        self.adjacency = [np.nonzero(edge[i])[0].tolist() for i in range(n)]
        self._navigable = {}
        self._rows = {}

    def __len__(self):
        return len(self.ids)

    def edge_length(self, a, b):
        d = self.pos[a] - self.pos[b]
        return ((d[0] ** 2) + (d[1] ** 2) + (d[2] ** 2)) ** 0.5

    def dijkstra(self, source):
        """(dist, pred) from `source` (heapq); pred[v] = v's predecessor towards source."""
        row = self._rows.get(source)
        if row is not None:
            return row
        n = len(self.ids)
        dist = [math.inf] * n
        pred = [-1] * n
        dist[source] = 0.0
        heap = [(0.0, source)]
        while heap:
            d, u = heapq.heappop(heap)
            if d > dist[u]:
                continue
            for v in self.adjacency[u]:
                nd = d + self.edge_length(u, v)
                if nd < dist[v]:
                    dist[v] = nd
                    pred[v] = u
                    heapq.heappush(heap, (nd, v))
        row = (dist, pred)
        self._rows[source] = row
        return row

    def distance(self, a, b):
        return self.dijkstra(b)[0][a]

    def next_hop(self, here, goal):
        """The next viewpoint index on the shortest path here -> goal (here at the goal; None
        when unreachable)."""
        if here == goal:
            return here
        p = self.dijkstra(goal)[1][here]
        return None if p < 0 else p

    def navigable(self, ix, view):
        """MatterSim navigableLocations of viewpoint ix looking at discretized view `view`:
        a list of (j, rel_heading, rel_elevation, rel_distance), [0] = ix itself."""
        key = ix * VIEW_COUNT + view
        out = self._navigable.get(key)
        if out is not None:
            return out
        heading = discrete_heading(view)
        elevation = discrete_elevation(view)
        adjusted = math.pi / 2.0 - heading
        cam_x = np.float32(math.cos(adjusted))
        cam_y = np.float32(math.sin(adjusted))
        mask = self.unobstructed[ix] & self.included
        mask[ix] = False
        js = np.nonzero(mask)[0]
        t = self.pos_f[js] - self.pos_f[ix]
        tx, ty, tz = t[:, 0], t[:, 1], t[:, 2]
        length = np.sqrt(tx * tx + ty * ty + tz * tz)
        flat = np.sqrt(tx * tx + ty * ty)
        rel_elevation = np.arctan2(tz.astype(np.float64), flat.astype(np.float64)) - elevation
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.float32(1.0) / flat
            cos_angle = ((tx * inv) * cam_x + (ty * inv) * cam_y).astype(np.float64)
        keep = cos_angle >= COS_HALF_HFOV  # NaN (a vertical neighbour) is never kept
        rel_heading = np.arctan2(tx * cam_y - ty * cam_x, tx * cam_x + ty * cam_y)
        entries = [(int(j), float(h), float(e), float(d))
                   for j, h, e, d, k in zip(js, rel_heading, rel_elevation, length, keep) if k]
        entries.sort(key=lambda x: math.sqrt(x[1] * x[1] + x[2] * x[2]))
        out = [(ix, 0.0, 0.0, 0.0)] + entries
        self._navigable[key] = out
        return out


class World:
    """A dataset directory: train episodes (one per instruction), connectivity graphs (loaded
    per scan on first use) and deterministic random view features [36, feature_dim] per
    (scan, viewpoint) (the features' values do not change the cost of a step)."""

    FEATURE_CACHE_LIMIT = 6000  # viewpoints kept (about 1.8 GB at 2048 floats per view)

    def __init__(self, data_dir, feature_dim=None, split="train"):
        if not os.path.isdir(data_dir):
            raise InputError("%s: data directory not found" % data_dir)
        self.data_dir = data_dir
        world_json = os.path.join(data_dir, "world.json")
        declared = None
        if os.path.isfile(world_json):
            with open(world_json) as f:
                declared = json.load(f).get("feature_dim")
        self.feature_dim = int(feature_dim or declared or 2048)
        split_path = os.path.join(data_dir, "R2R_%s.json" % split)
        if not os.path.isfile(split_path):
            raise InputError("%s: split file not found" % split_path)
        with open(split_path) as f:
            self.raw_train = json.load(f)
        # One episode per instruction (instr_id = path_id _ k), as R2RBatch and our loader do.
        self.train = []
        for item in self.raw_train:
            for k, instruction in enumerate(item["instructions"]):
                ep = dict(item)
                del ep["instructions"]
                ep["instruction"] = instruction
                ep["instr_id"] = "%s_%d" % (item["path_id"], k)
                self.train.append(ep)
        self.connectivity_dir = os.path.join(data_dir, "connectivity")
        if not os.path.isdir(self.connectivity_dir):
            raise InputError("%s: connectivity directory not found" % self.connectivity_dir)
        self._graphs = {}
        self._features = {}
        self._panoramas = {}

    def graph(self, scan):
        g = self._graphs.get(scan)
        if g is None:
            path = os.path.join(self.connectivity_dir, "%s_connectivity.json" % scan)
            if not os.path.isfile(path):
                raise InputError("%s: connectivity file not found" % path)
            with open(path) as f:
                g = ScanGraph(scan, json.load(f), path)
            self._graphs[scan] = g
        return g

    def preload(self, episodes=None, features=True):
        """Loads every graph the episodes' scans need, their navigable tables (the simulator's
        part: C++ in MatterSim and in our build) and, with `features`, every viewpoint's
        features (the references read the whole feature file at start), so that timed
        iterations do not pay first-visit costs."""
        scans = sorted({ep["scan"] for ep in (episodes if episodes is not None else self.train)})
        for scan in scans:
            g = self.graph(scan)
            for ix in range(len(g)):
                for view in range(VIEW_COUNT):
                    g.navigable(ix, view)
                if features:
                    self._features_unbounded = True
                    self.features(scan, g.ids[ix])

    _features_unbounded = False

    def features(self, scan, viewpoint):
        """float32 tensor [36, feature_dim], deterministic per (scan, viewpoint), cached."""
        key = (scan, viewpoint)
        f = self._features.get(key)
        if f is None:
            gen = torch.Generator()
            gen.manual_seed(zlib.crc32(("%s/%s" % key).encode()))
            f = torch.rand(VIEW_COUNT, self.feature_dim, generator=gen)
            if not self._features_unbounded and len(self._features) >= self.FEATURE_CACHE_LIMIT:
                self._features.pop(next(iter(self._features)))
            self._features[key] = f
        return f

    def panorama(self, scan, ix):
        """EnvDrop's absolute candidates of viewpoint ix (make_candidate's sweep, cached per
        scan_viewpoint as EnvDrop's buffered_state_dict): dicts with ix, viewpointId, pointId,
        idx, normalized_heading, elevation, distance."""
        key = (scan, ix)
        out = self._panoramas.get(key)
        if out is not None:
            return out
        g = self.graph(scan)
        order = []
        sweep = ((view, view) for view in range(VIEW_COUNT))
        for order, c, view, _, k, rh, re_, rd in closest_candidates(g, ix, sweep):
            c.update(pointId=view, idx=k, normalized_heading=discrete_heading(view) + rh,
                     elevation=discrete_elevation(view) + re_, distance=rd)
        self._panoramas[key] = order
        return order


def discrete_heading(view):
    return (view % HEADING_COUNT) * HEADING_INCREMENT


def discrete_elevation(view):
    row = view // HEADING_COUNT
    return -ELEVATION_INCREMENT if row == 0 else ELEVATION_INCREMENT if row == 2 else 0.0


def angle_feature(heading, elevation, size=ANGLE_FEATURE_SIZE):
    """EnvDrop utils.angle_feature: [sin h, cos h, sin e, cos e] repeated size/4 times."""
    return np.array([math.sin(heading), math.cos(heading), math.sin(elevation),
                     math.cos(elevation)] * (size // 4), dtype=np.float32)


def sf_loc_embedding(heading, elevation, size=SF_LOC_EMBEDDING_SIZE):
    """Speaker-Follower's loc embedding: four blocks of size/4 (sin h, cos h, sin e, cos e)."""
    block = size // 4
    return np.repeat(np.array([math.sin(heading), math.cos(heading), math.sin(elevation),
                               math.cos(elevation)], dtype=np.float32), block)


_POINT_ANGLES = {}


def point_angle_features(view_index):
    """EnvDrop get_point_angle_feature(view_index): [36, 128] float tensor."""
    t = _POINT_ANGLES.get(view_index)
    if t is None:
        base = (view_index % HEADING_COUNT) * RADIANS_30
        t = torch.from_numpy(np.stack([
            angle_feature(discrete_heading(v) - base, discrete_elevation(v))
            for v in range(VIEW_COUNT)]))
        _POINT_ANGLES[view_index] = t
    return t


_SF_VIEW_LOC = {}


def sf_view_loc_embeddings(agent_view):
    """Speaker-Follower build_viewpoint_loc_embedding(agent_view): [36, 128] float tensor."""
    t = _SF_VIEW_LOC.get(agent_view)
    if t is None:
        rows = []
        for v in range(VIEW_COUNT):
            steps = (v - agent_view) % HEADING_COUNT
            rows.append(sf_loc_embedding(steps * HEADING_INCREMENT,
                                         (v // HEADING_COUNT - 1) * HEADING_INCREMENT))
        t = torch.from_numpy(np.stack(rows))
        _SF_VIEW_LOC[agent_view] = t
    return t


# ---- tokenizer ---------------------------------------------------------------------------------

def _is_word_char(ch):
    o = ord(ch)
    if o < 0x80:
        return ch.isalnum() or ch == "_"
    if 0xA0 <= o <= 0xBF or o in (0xD7, 0xF7) or 0x2000 <= o <= 0x206F or 0x3000 <= o <= 0x303F:
        return False
    return True


_PUNCT = set("!\"#$%&'()*+,-./:;<=>?@[\\]^_`{|}~")


def split_sentence(sentence):
    """R2R's Tokenizer.split_sentence as src/data/tokenizer.cpp implements it: lower-cased
    runs of word / non-word characters; punctuation runs split into characters (not '...')."""
    s = sentence.strip().lower()
    tokens = []
    i = 0
    while i < len(s):
        word = _is_word_char(s[i])
        j = i
        while j < len(s) and _is_word_char(s[j]) == word:
            j += 1
        piece = s[i:j].strip()
        i = j
        if not piece:
            continue
        if all(c in _PUNCT for c in piece) and not all(c == "." for c in piece):
            tokens.extend(piece)
        else:
            tokens.append(piece)
    return tokens


class Vocab:
    """The R2R word vocabulary built from the train instructions as WordTokenizer::build does:
    <PAD> <UNK> <EOS>, words with count >= min_count by descending count (ties: first seen),
    then <BOS> (the vln convention)."""

    PAD, UNK, EOS = 0, 1, 2

    def __init__(self, episodes, min_count=5, max_length=80):
        counts = {}
        for ep in episodes:
            for tok in split_sentence(ep["instruction"]):
                counts[tok] = counts.get(tok, 0) + 1
        words = sorted(counts.items(), key=lambda kv: -kv[1])  # stable: first-seen ties
        self.itos = ["<PAD>", "<UNK>", "<EOS>"] + [w for w, c in words if c >= min_count]
        self.itos.append("<BOS>")
        self.stoi = {w: i for i, w in enumerate(self.itos)}
        self.bos = self.stoi["<BOS>"]
        self.max_length = max_length
        self._memo = {}

    @property
    def size(self):
        return len(self.itos)

    def encode(self, text):
        return [self.stoi.get(t, self.UNK) for t in split_sentence(text)]

    def encode_follower(self, text):
        """encode_seq2seq: the instruction reversed, then EOS, capped at max_length."""
        ids = self.encode(text)[::-1] + [self.EOS]
        return ids[:self.max_length]

    def encode_speaker(self, text):
        """The speaker's targets: words in order, then EOS, capped at max_length."""
        ids = self.encode(text) + [self.EOS]
        return ids[:self.max_length]

    def encode_batch(self, instructions, kind="follower"):
        """(LongTensor [B, L] padded with 0, LongTensor [B] lengths). Each instruction is
        tokenised once and remembered (the references encode the split when they load it)."""
        enc = self.encode_follower if kind == "follower" else self.encode_speaker
        memo = self._memo.setdefault(kind, {})
        seqs = []
        for t in instructions:
            ids = memo.get(t)
            if ids is None:
                ids = memo[t] = enc(t)
            seqs.append(ids)
        longest = max(1, max(len(s) for s in seqs))
        tokens = torch.zeros(len(seqs), longest, dtype=torch.long)
        for i, s in enumerate(seqs):
            tokens[i, :len(s)] = torch.tensor(s, dtype=torch.long)
        lengths = torch.tensor([len(s) for s in seqs], dtype=torch.long)
        return tokens, lengths


# ---- simulator ---------------------------------------------------------------------------------

class SimState:
    __slots__ = ("scan", "graph", "ix", "heading", "elevation", "view_index", "nav", "step")


class Simulator:
    """MatterSim's discretized navigation (one environment per batch slot)."""

    def __init__(self, world, batch_size):
        self.world = world
        self.states = [SimState() for _ in range(batch_size)]

    def _set_view(self, s, heading, elevation):
        h = math.fmod(heading, math.pi * 2.0)
        while h < 0.0:
            h += math.pi * 2.0
        step = int(math.floor(h / HEADING_INCREMENT + 0.5))  # lround (h >= 0)
        if step == HEADING_COUNT:
            step = 0
        s.heading = step * HEADING_INCREMENT
        if elevation < -ELEVATION_INCREMENT / 2.0:
            s.elevation, s.view_index = -ELEVATION_INCREMENT, step
        elif elevation > ELEVATION_INCREMENT / 2.0:
            s.elevation, s.view_index = ELEVATION_INCREMENT, step + 2 * HEADING_COUNT
        else:
            s.elevation, s.view_index = 0.0, step + HEADING_COUNT
        s.nav = s.graph.navigable(s.ix, s.view_index)

    def new_episode(self, i, scan, viewpoint, heading, elevation=0.0):
        s = self.states[i]
        s.scan = scan
        s.graph = self.world.graph(scan)
        if viewpoint not in s.graph.index:
            raise InputError("%s: unknown viewpoint %s" % (s.graph.source, viewpoint))
        s.ix = s.graph.index[viewpoint]
        s.step = 0
        self._set_view(s, heading, elevation)

    def make_action(self, i, index, heading, elevation):
        s = self.states[i]
        if not 0 <= index < len(s.nav):
            raise RuntimeError("invalid action index %d (%d navigable)" % (index, len(s.nav)))
        s.ix = s.nav[index][0]
        s.step += 1
        h = HEADING_INCREMENT if heading > 0 else -HEADING_INCREMENT if heading < 0 else 0.0
        e = ELEVATION_INCREMENT if elevation > 0 else -ELEVATION_INCREMENT if elevation < 0 else 0.0
        self._set_view(s, s.heading + h, s.elevation + e)


# ---- Seq2Seq's low-level environment -----------------------------------------------------------

def low_level_teacher(s, goal):
    """MatterSim env.py _shortest_path_action as src/sim/teacher.cpp implements it."""
    g = s.graph
    if s.ix == goal:
        return END
    nxt = g.next_hop(s.ix, goal)
    if nxt is None:
        raise InputError("%s: goal unreachable" % g.source)
    limit = math.pi / 6.0
    row = s.view_index // 12
    for k, (j, rh, re_, _) in enumerate(s.nav):
        if j != nxt:
            continue
        if rh > limit:
            return RIGHT
        if rh < -limit:
            return LEFT
        if re_ > limit and row < 2:
            return UP
        if re_ < -limit and row > 0:
            return DOWN
        return FORWARD
    if row == 0:
        return UP
    if row == 2:
        return DOWN
    dx = float(g.pos_f[nxt][0] - g.pos_f[s.ix][0])
    dy = float(g.pos_f[nxt][1] - g.pos_f[s.ix][1])
    target = math.pi / 2.0 - math.atan2(dy, dx)
    if target < 0:
        target += 2.0 * math.pi
    h = s.heading
    if h > target and h - target < math.pi:
        return LEFT
    if target > h and target - h > math.pi:
        return LEFT
    return RIGHT


class LowLevelEnv:
    """Seq2Seq's batch: observations hold the current view's feature [feature_dim], the
    navigable count (forward is masked when <= 1) and the teacher's low-level action."""

    def __init__(self, world, batch_size):
        self.world = world
        self.sim = Simulator(world, batch_size)
        self.episodes = []

    def reset(self, episodes):
        self.episodes = episodes
        self.goals = []
        for i, ep in enumerate(episodes):
            self.sim.new_episode(i, ep["scan"], ep["path"][0], ep["heading"], 0.0)
            self.goals.append(self.sim.states[i].graph.index[ep["path"][-1]])
        return self.observations()

    def observations(self):
        obs = []
        for i in range(len(self.episodes)):
            s = self.sim.states[i]
            vp = s.graph.ids[s.ix]
            obs.append({
                "scan": s.scan,
                "viewpoint": vp,
                "view_index": s.view_index,
                "heading": s.heading,
                "elevation": s.elevation,
                "feature": self.world.features(s.scan, vp)[s.view_index],
                "navigable_count": len(s.nav),
                "teacher": low_level_teacher(s, self.goals[i]),
            })
        return obs

    def step(self, actions):
        """actions: low-level action per agent (-1 or END: nothing happens)."""
        for i, a in enumerate(actions):
            if a < 0 or a > FORWARD:
                continue
            if a == FORWARD and len(self.sim.states[i].nav) <= 1:
                continue
            self.sim.make_action(i, *ACTION_TUPLES[a])
        return self.observations()


# ---- EnvDrop's panoramic environment -----------------------------------------------------------

class PanoramicEnv:
    """EnvDrop's panoramic batch: per agent the candidates (make_candidate, heading relative to
    the agent's view) with their [feature of pointId ; angle feature] rows; STOP is the index
    after the last candidate (all-zero row); the teacher is the next shortest-path hop's
    candidate, STOP at the goal, -1 once ended."""

    def __init__(self, world, batch_size):
        self.world = world
        self.sim = Simulator(world, batch_size)
        self.episodes = []

    def reset(self, episodes):
        self.episodes = episodes
        self.goals, self.ended, self.trajectories = [], [], []
        for i, ep in enumerate(episodes):
            self.sim.new_episode(i, ep["scan"], ep["path"][0], ep["heading"], 0.0)
            s = self.sim.states[i]
            self.goals.append(s.graph.index[ep["path"][-1]])
            self.ended.append(False)
            self.trajectories.append([s.graph.ids[s.ix]])
        return self.observations()

    def observation(self, i):
        s = self.sim.states[i]
        g = s.graph
        vp = g.ids[s.ix]
        features = self.world.features(s.scan, vp)
        base = (s.view_index % HEADING_COUNT) * RADIANS_30
        candidates = []
        for c in self.world.panorama(s.scan, s.ix):
            c = dict(c)
            c["heading"] = c["normalized_heading"] - base
            c["feature"] = torch.cat([features[c["pointId"]],
                                      torch.from_numpy(angle_feature(c["heading"], c["elevation"]))])
            candidates.append(c)
        goal = self.goals[i]
        teacher = len(candidates)  # STOP
        if s.ix != goal:
            nxt = g.next_hop(s.ix, goal)
            for k, c in enumerate(candidates):
                if c["ix"] == nxt:
                    teacher = k
                    break
            else:
                raise InputError("%s: next hop %s is not a candidate" % (g.source, g.ids[nxt]))
        return {
            "scan": s.scan,
            "viewpoint": vp,
            "view_index": s.view_index,
            "heading": s.heading,
            "elevation": s.elevation,
            "features": features,
            "candidates": candidates,
            "teacher": -1 if self.ended[i] else teacher,
            "distance": g.distance(s.ix, goal),
        }

    def observations(self):
        return [self.observation(i) for i in range(len(self.episodes))]

    def view_features(self, obs):
        """EnvDrop's 36 view rows: [feature ; point angle feature] -> [36, D + 128]."""
        return torch.cat([obs["features"], point_angle_features(obs["view_index"])], 1)

    def make_equiv_action(self, i, c):
        s = self.sim.states[i]
        level = s.view_index // 12
        target_level = c["pointId"] // 12
        while level < target_level:
            self.sim.make_action(i, *ACTION_TUPLES[UP])
            level += 1
        while level > target_level:
            self.sim.make_action(i, *ACTION_TUPLES[DOWN])
            level -= 1
        while s.view_index != c["pointId"]:
            self.sim.make_action(i, *ACTION_TUPLES[RIGHT])
        assert s.nav[c["idx"]][0] == c["ix"]
        self.sim.make_action(i, c["idx"], 0, 0)
        self.trajectories[i].append(s.graph.ids[s.ix])

    def step(self, choices, observations=None):
        """choices: candidate index per agent; len(candidates) = STOP; -1 = nothing. Returns
        the new observations: only agents that moved are observed again (as our C++ env);
        an agent that stopped keeps its observation with teacher -1."""
        obs = observations or self.observations()
        new = list(obs)
        for i, choice in enumerate(choices):
            if choice < 0 or self.ended[i]:
                continue
            if choice == len(obs[i]["candidates"]):
                self.ended[i] = True
                new[i] = dict(obs[i], teacher=-1)
                continue
            self.make_equiv_action(i, obs[i]["candidates"][choice])
            new[i] = self.observation(i)
        return new


# ---- Speaker-Follower's panoramic environment --------------------------------------------------

def _canonical_angle(x):
    return x - 2 * math.pi * round(x / (2 * math.pi))  # Python 3 round: half to even


class SpeakerFollowerEnv:
    """Speaker-Follower's panoramic batch: [STOP] + candidates sorted by |rel_heading| (the 36
    view sweep is redone for every observation, as env.py _get_panorama_states does; the
    navigable lists it reads are the simulator's), 4x32 loc embeddings."""

    def __init__(self, world, batch_size):
        self.world = world
        self.sim = Simulator(world, batch_size)
        self.episodes = []

    def reset(self, episodes):
        self.episodes = episodes
        self.goals, self.ended = [], []
        for i, ep in enumerate(episodes):
            self.sim.new_episode(i, ep["scan"], ep["path"][0], ep["heading"], 0.0)
            s = self.sim.states[i]
            self.goals.append(s.graph.index[ep["path"][-1]])
            self.ended.append(False)
        return self.observations()

    def panorama_candidates(self, s):
        g = s.graph
        heading_step = s.view_index % 12
        order = []
        sweep = ((rel, (heading_step + rel % 12) % 12 + 12 * (rel // 12))
                 for rel in range(VIEW_COUNT))
        for order, c, rel_view, abs_view, _, rh, re_, _ in closest_candidates(g, s.ix, sweep):
            c["absViewIndex"] = abs_view
            c["rel_heading"] = _canonical_angle((rel_view % 12) * (math.pi / 6.0) + rh)
            c["rel_elevation"] = (rel_view // 12 - 1) * (math.pi / 6.0) + re_
        order.sort(key=lambda c: abs(c["rel_heading"]))
        return order

    def observation(self, i):
        s = self.sim.states[i]
        g = s.graph
        vp = g.ids[s.ix]
        features = self.world.features(s.scan, vp)
        candidates = self.panorama_candidates(s)
        # Action embeddings: STOP (zeros) first, then [feature of absViewIndex ; loc embedding].
        rows = [torch.zeros(self.world.feature_dim + SF_LOC_EMBEDDING_SIZE)]
        for c in candidates:
            rows.append(torch.cat([features[c["absViewIndex"]], torch.from_numpy(
                sf_loc_embedding(c["rel_heading"], c["rel_elevation"]))]))
        goal = self.goals[i]
        teacher = 0
        if s.ix != goal:
            nxt = g.next_hop(s.ix, goal)
            for k, c in enumerate(candidates):
                if c["ix"] == nxt:
                    teacher = k + 1
                    break
            else:
                raise InputError("%s: next hop %s is not a candidate" % (g.source, g.ids[nxt]))
        return {
            "scan": s.scan,
            "viewpoint": vp,
            "view_index": s.view_index,
            "features": features,
            "candidates": candidates,
            "action_embedding": torch.stack(rows),
            "teacher": -1 if self.ended[i] else teacher,
        }

    def observations(self):
        return [self.observation(i) for i in range(len(self.episodes))]

    def panorama_features(self, obs):
        """[36, D + 128]: each view's feature with its loc embedding relative to the agent."""
        return torch.cat([obs["features"], sf_view_loc_embeddings(obs["view_index"])], 1)

    def navigate_to(self, i, c):
        s = self.sim.states[i]
        heading = ((c["absViewIndex"] % 12) - (s.view_index % 12) + 6) % 12 - 6
        for _ in range(abs(heading)):
            self.sim.make_action(i, *ACTION_TUPLES[RIGHT if heading > 0 else LEFT])
        elevation = c["absViewIndex"] // 12 - s.view_index // 12
        for _ in range(abs(elevation)):
            self.sim.make_action(i, *ACTION_TUPLES[UP if elevation > 0 else DOWN])
        for k in range(1, len(s.nav)):
            if s.nav[k][0] == c["ix"]:
                self.sim.make_action(i, k, 0, 0)
                return
        raise RuntimeError("candidate %s not navigable" % c["viewpointId"])

    def step(self, actions, observations=None):
        """actions: 0 = STOP, k = candidate k-1, -1 = nothing (ended). Returns the new
        observations: only agents that moved are observed again (as our C++ env); an agent
        that stopped keeps its observation with teacher -1."""
        obs = observations or self.observations()
        new = list(obs)
        for i, a in enumerate(actions):
            if a < 0 or self.ended[i]:
                continue
            if a == 0:
                self.ended[i] = True
                new[i] = dict(obs[i], teacher=-1)
                continue
            self.navigate_to(i, obs[i]["candidates"][a - 1])
            new[i] = self.observation(i)
        return new


# ---- batching and timing -----------------------------------------------------------------------

class Batcher:
    """Shuffled epochs over n episodes, batch_size at a time (an epoch's tail continues into
    the next epoch, as our EpisodeBatcher)."""

    def __init__(self, n, batch_size, seed=1):
        self.n = n
        self.batch_size = batch_size
        self.rng = random.Random(seed)
        self.order = []
        self.cursor = 0
        self._shuffle()

    def _shuffle(self):
        self.order = list(range(self.n))
        self.rng.shuffle(self.order)
        self.cursor = 0

    def next(self, batch_size=None):
        out = []
        want = batch_size or self.batch_size
        while len(out) < want:
            if self.cursor == self.n:
                self._shuffle()
            out.append(self.order[self.cursor])
            self.cursor += 1
        return out


def peak_rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: kB


# Decoder steps taken so far (each rollout loop counts its decoder calls): sampled rollouts end
# where each side's random policy stops them, so a time per step is compared as well.
_decoder_steps = [0]


def count_decoder_step():
    _decoder_steps[0] += 1


def measure(step_fn, warmup=3, iters=20):
    """Runs step_fn (one full training iteration; may return the loss) warmup + iters times;
    time.perf_counter around each timed iteration."""
    losses, steps = [], []
    for k in range(warmup):
        loss = step_fn()
        log("warmup %d/%d loss %s" % (k + 1, warmup, _fmt(loss)))
    seconds, cpu = [], []
    for k in range(iters):
        t0 = time.perf_counter()
        c0 = time.process_time()
        s0 = _decoder_steps[0]
        loss = step_fn()
        cpu.append(time.process_time() - c0)
        steps.append(_decoder_steps[0] - s0)
        seconds.append(time.perf_counter() - t0)
        losses.append(None if loss is None else float(loss))
        log("iter %d/%d %.4f s (cpu %.4f s) loss %s" % (k + 1, iters, seconds[-1], cpu[-1],
                                                        _fmt(loss)))
    return {
        "seconds_per_iter": seconds,
        "median_s": statistics.median(seconds) if seconds else None,
        # process CPU seconds (all threads): what a loaded machine does not inflate
        "cpu_seconds_per_iter": cpu,
        "median_cpu_s": statistics.median(cpu) if cpu else None,
        "steps_per_iter": steps,
        "cpu_ms_per_step": 1e3 * sum(cpu) / sum(steps) if sum(steps) else None,
        "peak_rss_mb": peak_rss_mb(),
        "losses": losses,
    }


def _fmt(loss):
    return "-" if loss is None else "%.4f" % float(loss)


def add_common_args(parser):
    parser.add_argument("--recipe", required=True)
    parser.add_argument("--data", default=None, help="dataset directory (default: the recipe's)")
    parser.add_argument("--set", dest="sets", action="append", default=[],
                        metavar="KEY=JSON", help="recipe override, repeatable")
    parser.add_argument("--iters", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--feature-dim", type=int, default=None,
                        help="random features of this size instead of the world's")
    return parser


def init_runtime(args):
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    random.seed(args.seed)
    np.random.seed(args.seed)


def make_optimizer(recipe, parameters):
    """Our make_optimizer: adam | rmsprop | sgd with the recipe's lr and weight decay."""
    kind = recipe_get(recipe, "train.optimizer")
    lr = recipe_get(recipe, "train.lr")
    wd = recipe_get(recipe, "train.weight_decay")
    momentum = recipe_get(recipe, "train.momentum")
    parameters = [p for p in parameters if p.requires_grad]
    if kind == "adam":
        return torch.optim.Adam(parameters, lr=lr, weight_decay=wd)
    if kind == "rmsprop":
        return torch.optim.RMSprop(parameters, lr=lr, weight_decay=wd, momentum=momentum)
    if kind == "sgd":
        return torch.optim.SGD(parameters, lr=lr, weight_decay=wd, momentum=momentum)
    raise InputError("train.optimizer: unknown optimiser %r" % kind)


def learning_rate(recipe, iteration):
    """Training::learning_rate: constant, or linear decay to 0 at train.iters."""
    lr = recipe_get(recipe, "train.lr")
    if recipe_get(recipe, "train.lr_schedule") == "linear":
        return lr * (1.0 - float(iteration) / float(recipe_get(recipe, "train.iters")))
    return lr


class TrainLoop:
    """The trainer's iteration around an agent's loss: reseed, set the lr, draw a batch,
    zero_grad, forward (rollout) -> loss, backward, clip (train.grad_clip > 0, per group),
    optimiser step. `loss_fn(batch)` returns the total loss; `optimizers` and `clip_groups`
    are lists."""

    def __init__(self, recipe, world, loss_fn, optimizers, clip_groups, seed=1):
        self.recipe = recipe
        self.world = world
        self.loss_fn = loss_fn
        self.optimizers = optimizers
        self.clip_groups = clip_groups
        self.grad_clip = float(recipe_get(recipe, "train.grad_clip"))
        self.batch_size = int(recipe_get(recipe, "train.batch_size"))
        self.batcher = Batcher(len(world.train), self.batch_size, seed)
        self.iteration = 0
        self.seed = seed

    def step(self, batch_size=None):
        torch.manual_seed(self.seed + self.iteration)  # as bench/bench_train_step.cpp
        lr = learning_rate(self.recipe, self.iteration)
        for opt in self.optimizers:
            for group in opt.param_groups:
                group["lr"] = lr
        batch = [self.world.train[k] for k in self.batcher.next(batch_size)]
        loss = self.loss_fn(batch)
        for opt in self.optimizers:
            opt.zero_grad()
        loss.backward()
        if self.grad_clip > 0:
            for group in self.clip_groups:
                torch.nn.utils.clip_grad_norm_(group, self.grad_clip)
        for opt in self.optimizers:
            opt.step()
        self.iteration += 1
        return loss.item()
