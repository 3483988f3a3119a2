"""vln.FeatureStore: the values numpy sees are the TSV's (decoded here independently, as
EnvDrop's read_img_features does: base64 of float32[36][D]), read through the binary cache, as
read-only views of the store's memory (the memory-mapped cache file once a cache is written; the
heap without one) that keep the store alive.

usage: test_features.py FEATURES_TSV
"""
import base64
import csv
import gc
import os
import shutil
import sys
import tempfile

import numpy as np

import vln
from support import check


def decode_tsv(path):
    features = {}
    with open(path, newline="") as f:
        for row in csv.reader(f, delimiter="\t"):
            scan, viewpoint, _, _, _, blob = row
            values = np.frombuffer(base64.b64decode(blob), dtype=np.float32)
            features[(scan, viewpoint)] = values.reshape(36, -1)
    return features


def check_views(store, expected):
    block = store.array()
    check(block.shape == (len(expected), 36, store.dim) and block.dtype == np.float32,
          "array() has shape %s %s" % (block.shape, block.dtype))
    check(not block.flags.writeable, "array() is writeable")
    for row in range(len(store)):
        key = store.key(row)
        view = store[key]
        check(np.array_equal(view, expected[key]), "%s: values differ from the TSV" % (key,))
        check(np.array_equal(block[row], view), "array()[%d] != store[%s]" % (row, key))
        check(np.shares_memory(view, block) and np.shares_memory(store.get(*key), block),
              "store[%s] is a copy" % (key,))
        check(key in store, "%s not in store" % (key,))
    check(np.shares_memory(np.asarray(store), block), "the buffer protocol copies")
    check(memoryview(store).readonly, "memoryview(store) is writeable")
    try:
        block[0, 0, 0] = 1.0
        check(False, "wrote into a read-only view")
    except ValueError:
        pass


def check_lifetime(path, expected):
    """A view outlives every name of its store."""
    store = vln.FeatureStore(path)
    key = store.key(0)
    view = store[key]
    del store
    gc.collect()
    check(np.array_equal(view, expected[key]), "a view lost its values when the store went")


def check_errors(store, tmp):
    check(store.get("nope", "nope") is None, "get() of a missing key is not None")
    try:
        store["nope", "nope"]
        check(False, "store[missing] did not raise")
    except KeyError as error:
        check("nope" in str(error), "KeyError %r does not name the key" % str(error))
    bad = os.path.join(tmp, "bad.tsv")
    with open(bad, "w") as f:
        f.write("scan\tvp\t640\t480\t60\tnot-base64!\r\n")
    try:
        vln.FeatureStore(bad)
        check(False, "a bad TSV was read")
    except vln.DataError as error:
        check(bad in str(error), "DataError %r does not name the file" % str(error))


def main(tsv):
    expected = decode_tsv(tsv)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "features.tsv")  # the cache is written beside it, not in the source
        shutil.copy(tsv, path)
        first = vln.FeatureStore(path)
        check(os.path.exists(path + ".cache"), "no binary cache was written")
        written = os.stat(path + ".cache").st_ino
        cached = vln.FeatureStore(path)  # a cache that did not match would be replaced
        check(os.stat(path + ".cache").st_ino == written, "the second read rebuilt the cache")
        uncached = vln.FeatureStore(path, use_cache=False)
        check(first.memory_mapped and cached.memory_mapped and not uncached.memory_mapped,
              "memory_mapped: parsed and cached %s, from the cache %s, without one %s"
              % (first.memory_mapped, cached.memory_mapped, uncached.memory_mapped))
        check(len(cached) == len(expected) and cached.dim == next(iter(expected.values())).shape[1],
              "size %d x %d" % (len(cached), cached.dim))
        check((cached.image_w, cached.image_h, cached.vfov) == (640, 480, 60), "header")
        for store in (first, cached, uncached):
            check_views(store, expected)
        check_lifetime(path, expected)
        check_errors(cached, tmp)
    print("FeatureStore: %d viewpoints x 36 x %d, zero-copy read-only views: ok"
          % (len(expected), next(iter(expected.values())).shape[1]))


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
