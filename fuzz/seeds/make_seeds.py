"""Seeds that need Python's own writers: pickles (with stand-ins for the chumpy and scipy
classes the official SMPL file holds), .npy / .npz (numpy), safetensors (by hand) and torch
checkpoints (torch.save, zip and legacy). Tiny shapes: a seed only has to reach the code.

Run from the repository root: python3 fuzz/seeds/make_seeds.py (numpy and torch needed).
The fixture-based seeds come from `cargo run -p grouprec-fuzz --example write_seeds`.
"""
import collections
import io
import json
import os
import pickle
import struct
import sys
import types
import zipfile

import numpy as np

CORPUS = os.path.join(os.path.dirname(__file__), "..", "corpus")


def put(target, name, data, prefix=b""):
    d = os.path.join(CORPUS, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(prefix + data)


def fake_class(module, name, state_of):
    """A class pickled as `module.name` via NEWOBJ + BUILD(state), as scipy and chumpy are."""
    parts = module.split(".")
    for k in range(1, len(parts)):
        sys.modules.setdefault(".".join(parts[:k]), types.ModuleType(".".join(parts[:k])))
    mod = sys.modules.setdefault(module, types.ModuleType(module))
    cls = type(name, (object,), {"__reduce_ex__": lambda self, proto: (
        __import__("copyreg").__newobj__, (type(self),), state_of(self))})
    cls.__module__ = module
    setattr(mod, name, cls)
    return cls


Csc = fake_class("scipy.sparse._csc", "csc_matrix", lambda s: s.state)
Ch = fake_class("chumpy.ch", "Ch", lambda s: {"x": s.x, "_dirty_vars": set()})


def csc(dense):
    dense = np.asarray(dense, dtype=np.float64)
    m = Csc()
    data, indices, indptr = [], [], [0]
    for j in range(dense.shape[1]):
        for i in range(dense.shape[0]):
            if dense[i, j] != 0:
                data.append(dense[i, j])
                indices.append(i)
        indptr.append(len(data))
    m.state = {"_shape": dense.shape, "maxprint": 50, "indices": np.array(indices, np.int32),
               "indptr": np.array(indptr, np.int32), "data": np.array(data)}
    return m


def ch(x):
    c = Ch()
    c.x = x
    return c


V = 4
rng = np.random.default_rng(0)
model = {
    "v_template": rng.standard_normal((V, 3)),
    "shapedirs": rng.standard_normal((V, 3, 2)),
    "posedirs": np.zeros((V, 3, 207)),
    "J_regressor": np.full((24, V), 1.0 / V),
    "weights": np.full((V, 24), 1.0 / 24),
    "kintree_table": np.array([[4294967295] + [max(0, i - 1) for i in range(1, 24)],
                               list(range(24))], dtype=np.int64),
    "f": np.array([[0, 1, 2], [1, 2, 3]], dtype=np.uint32),
}

# --- pickle_raw / pickle_grammar: plain data at every protocol.
plain = {
    "dict_list": {"a": [1, 2.5, None, True, "x", b"\x00\xff"]},
    "arrays": {"f8": np.arange(6, dtype="<f8").reshape(2, 3),
               "f4F": np.asfortranarray(np.ones((2, 2), ">f4")),
               "i8": np.array([1, -2], dtype=np.int64), "u1": np.array([255], np.uint8),
               "b": np.array([True, False]), "f2": np.array([1.5], np.float16),
               "empty": np.zeros((0, 3))},
    "scalars": {"s": np.float32(1.5), "i": np.int64(7), "dt": np.dtype("f8")},
    "ordered": collections.OrderedDict([("k", 1), ("j", {1, 2}), ("f", frozenset([3]))]),
    "sparse_chumpy": {"csc": csc([[0, 1.0], [2, 0]]), "ch": ch(np.ones((1, 2)))},
}
for name, obj in plain.items():
    for proto in (0, 2, 4, 5):
        blob = pickle.dumps(obj, protocol=proto)
        put("pickle_raw", f"{name}_p{proto}.pkl", blob)
shared = [1, 2]
put("pickle_raw", "shared_p2.pkl", pickle.dumps({"a": shared, "b": shared}, protocol=2))
for k in range(4):
    put("pickle_grammar", f"random_{k}", bytes(rng.integers(0, 256, 64, dtype=np.uint8)))

# --- pkl_layouts (first byte 0 = SMPL_NEUTRAL.pkl layout): chumpy arrays, sparse regressor.
smpl = dict(model)
smpl["shapedirs"] = ch(model["shapedirs"])
smpl["J_regressor"] = csc(model["J_regressor"])
put("pkl_layouts", "smpl_official_p2.pkl", pickle.dumps(smpl, protocol=2), b"\x00")
put("pkl_layouts", "smpl_plain_p4.pkl", pickle.dumps(model, protocol=4), b"\x00")


def npy(array):
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


# --- npy (first byte 0 = body-model .npy reader).
for name, arr in {"f4": np.ones((2, 3), "<f4"), "f8_fortran": np.asfortranarray(
        np.arange(6.0).reshape(2, 3)), "i8": np.arange(3, dtype=np.int64),
        "u4_be": np.arange(4, dtype=">u4").reshape(2, 2), "f8_3d": np.zeros((2, 1, 2)),
        "regressor": np.full((2, 6890), 0.5, "<f4")[:, :8]}.items():
    put("npy", f"smpl_{name}.npy", npy(arr), b"\x00")


# --- npz: the smplx layout, stored and deflated.
def npz(arrays, compressed):
    buf = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buf, **arrays)
    return buf.getvalue()


put("npz", "model_stored.npz", npz(model, False))
put("npz", "model_deflated.npz", npz(model, True))


# --- safetensors: body model (0), feature shard (1), model weights (2).
def safetensors(tensors, metadata=None):
    header, offset, blobs = {}, 0, []
    for name, arr in tensors.items():
        dtype = {"float64": "F64", "float32": "F32", "int64": "I64", "int32": "I32"}[
            arr.dtype.name]
        raw = np.ascontiguousarray(arr).astype(arr.dtype.newbyteorder("<")).tobytes()
        header[name] = {"dtype": dtype, "shape": list(arr.shape),
                        "data_offsets": [offset, offset + len(raw)]}
        offset += len(raw)
        blobs.append(raw)
    if metadata:
        header["__metadata__"] = metadata
    text = json.dumps(header).encode()
    text += b" " * (-len(text) % 8)
    return struct.pack("<Q", len(text)) + text + b"".join(blobs)


body = {k: v.astype(np.float64) for k, v in model.items() if k != "kintree_table"}
body["parents"] = np.array([-1] + list(range(23)), np.int64)
body["f"] = model["f"].astype(np.int64)
body["J_regressor_halpe"] = np.full((2, V), 0.5)
put("safetensors", "body_model.safetensors", safetensors(body, {"format": "grouprec-smpl"}),
    b"\x00")
put("safetensors", "feature_shard.safetensors", safetensors(
    {"features": np.ones((2, 4), np.float32)},
    {"keys": json.dumps([["0", "0", "0"], ["0", "0", "1"]])}), b"\x01")
weights = {"head.0.weight": np.ones((2, 3), np.float32), "head.0.bias": np.zeros(2, np.float32),
           "cam_head.weight": np.full((3, 2), np.nan, np.float32)}
put("safetensors", "weights.safetensors", safetensors(weights), b"\x02")

# --- torch_checkpoint: torch.save zip and legacy, {'model': sd} and bare.
try:
    import torch

    sd = collections.OrderedDict(
        (k, torch.from_numpy(np.ascontiguousarray(v))) for k, v in weights.items())
    sd["num_batches_tracked"] = torch.tensor(3)
    sd["half"] = torch.ones(2, dtype=torch.float16)
    for name, obj in {"wrapped": {"model": sd, "epoch": 3}, "bare": sd}.items():
        for zip_format in (True, False):
            buf = io.BytesIO()
            torch.save(obj, buf, _use_new_zipfile_serialization=zip_format)
            kind = "zip" if zip_format else "legacy"
            put("torch_checkpoint", f"{name}_{kind}.pth", buf.getvalue())
except ImportError:
    print("torch not installed: no torch_checkpoint seeds", file=sys.stderr)
