"""Data, not code, on disk: a code-executing payload planted in every file of a run
folder and of the cache never runs; every loader refuses it with one line or ignores it.

Before the fix ``resume`` unpickled ``checkpoint.pkl`` and the preparation cache unpickled its
``*.pkl`` entries before any check. The payloads here are pickles whose unpickling creates a
marker file, written both as whole files and hidden inside otherwise valid files (a JSON
string, an HDF5 attribute and dataset the way PyTables stores pickled attributes, a pickled
object array in an ``.npy`` member of a data file).
"""

from __future__ import annotations

import ast
import io
import json
import pickle
import zipfile
from pathlib import Path

import h5py
import numpy as np
import pytest
import tinycase

from voidfabric import Snapshot
from voidfabric import cache as vcache
from voidfabric.errors import VoidfabricError
from voidfabric.io import datafile
from voidfabric.protocols.writers import SERIES_SCHEMA
from voidfabric.store import RunWriter, load_run, lock_holder

SRC = Path(__file__).resolve().parents[2] / "src" / "voidfabric"


class Planted:
    """Unpickling this creates ``marker``."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))



def test_the_checksum_is_the_formats(tmp_path):
    """The crafted data files below carry a valid checksum (so the loaders reach their
    content): the format's checksum, computed here from its statement, is the one written."""
    p = tmp_path / "d.vfdata"
    datafile.write_data(p, {"a": np.arange(3.0), "b": "x"}, kind="k", version=1)
    with zipfile.ZipFile(p) as z:
        members = [(n, z.read(n)) for n in z.namelist()]
    head = json.loads(dict(members)["header.json"])
    assert tinycase.datafile_sha256(m for m in members if m[0] != "header.json") == head["sha256"]

def _folder(tmp_path: Path) -> Path:
    """A complete run folder (records, events, snapshot, checkpoint, preparation)."""
    rng = np.random.default_rng(0)
    snap = Snapshot(np.eye(2) * 1e-2, rng.uniform(0, 1e-2, (6, 2)), np.full(6, 5e-4))
    import faultlib

    w = RunWriter.create(tmp_path / "run", faultlib.tiny_config().resolved(), SERIES_SCHEMA)
    w.append_records([{"t": 0.1 * k, "step": k, "gamma": 0.0, "tau": 1.0, "sigma_yy": 1e5}
                      for k in range(4)])
    w.add_snapshot(snap, step=2, t=0.2, gamma=0.0, reason="reversal", record=2)
    w.add_event({"kind": "reversal", "record": 2})
    w.write_preparation({"e_max": 0.3})
    w.write_checkpoint({"engine": {"x": np.arange(3.0)}, "shear": {"cycle": 1}})
    w.set_status("running", "checkpoint")
    w.close()
    return w.path


def _variants(path: Path, evil: bytes, obj: Planted) -> list[bytes]:
    """Ways of hiding ``evil`` in a file of ``path``'s kind (each a complete file's bytes)."""
    out = [evil]
    if path.suffix == ".json" or path.name == "writer.lock":
        out.append(json.dumps({"state": "running", "payload": evil.decode("latin-1")}).encode())
    if path.suffix == ".h5":
        buf = io.BytesIO()
        with h5py.File(buf, "w") as f:  # PyTables-style pickled attributes and a pickled blob
            for name in ("series", "index", "positions", "cell", "radii"):
                f.create_dataset(name, data=np.void(evil))
                f[name].attrs["CLASS"] = np.bytes_(evil)
            f.attrs["metadata"] = np.bytes_(evil)
        out.append(buf.getvalue())
    if path.suffix == ".vfdata":
        npy = io.BytesIO()
        np.lib.format.write_array(npy, np.array([obj], dtype=object), allow_pickle=True)
        members = {"payload.json": json.dumps({"engine": {"__array__": 0}}).encode(),
                   "arrays/0.npy": npy.getvalue()}
        head = {"format": datafile.FORMAT, "format_version": datafile.FORMAT_VERSION,
                "kind": "checkpoint" if path.name.startswith("checkpoint") else
                        f"cache.{path.parent.name}", "version": 1, "arrays": 1,
                "sha256": tinycase.datafile_sha256(members.items())}
        z = io.BytesIO()
        with zipfile.ZipFile(z, "w") as zf:
            zf.writestr("header.json", json.dumps(head))
            for name, data in members.items():
                zf.writestr(name, data)
        out.append(z.getvalue())
    return out


def _every_loader(run: Path, target: Path) -> None:
    """Run every loader of the package that reads ``target`` (and the cheap ones always)."""
    from voidfabric.cli import main
    from voidfabric.io import read_snapshot

    def attempt(fn):
        try:
            fn()
        except VoidfabricError as exc:  # a refusal: one line
            assert "\n" not in str(exc), str(exc)

    attempt(lambda: load_run(run))
    attempt(lambda: lock_holder(run))

    def checkpoint_side():
        with RunWriter.reopen(run) as w:
            w.read_checkpoint()

    attempt(checkpoint_side)
    for snap in sorted((run / "snapshots").glob("*.h5")):
        attempt(lambda s=snap: read_snapshot(s))
    for kind in ("limits", "prepared"):
        for entry in (vcache.cache_dir() / kind).iterdir():
            hit = vcache.read_entry(kind, entry.stem)
            if entry == target and entry.suffix == ".vfdata":
                assert hit is None  # the planted entry is a miss
    if target.parent.name == "snapshots":
        assert main(["describe", str(target)]) in (0, 2)
    if target.name in ("checkpoint.vfdata", "checkpoint.pkl", "config.json", "status.json",
                       "writer.lock"):
        assert main(["resume", str(run), "--no-progress"]) == 2  # refused, one line


def test_planted_payloads_never_run(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("VOIDFABRIC_CACHE", str(tmp_path / "cache"))
    marker = tmp_path / "MARKER"
    obj = Planted(marker)
    evil = pickle.dumps(obj)
    assert not marker.exists()
    run = _folder(tmp_path)
    vcache.write_entry("limits", "h1", {"e_max": 0.3}, {"e_max": 0.3})
    vcache.write_entry("prepared", "h2", {"state": {"x": np.zeros(2)}, "info": {}}, {})
    (vcache.cache_dir() / "prepared" / "old.pkl").write_bytes(evil)  # old-style entries
    (run / "checkpoint.pkl").write_bytes(evil)
    pristine = {p: p.read_bytes() for p in [*run.rglob("*"), *vcache.cache_dir().rglob("*")]
                if p.is_file()}
    names = {p.name for p in pristine}
    assert {"config.json", "status.json", "events.json", "preparation.json", "series.h5",
            "snapshots.h5", "snap_00000.h5", "checkpoint.vfdata", "writer.lock",
            "h1.vfdata", "h1.json", "h2.vfdata", "old.pkl", "checkpoint.pkl"} <= names
    tried = 0
    for target in pristine:
        for bad in _variants(target, evil, obj):
            for p, data in pristine.items():  # every other file intact
                p.write_bytes(data)
            target.write_bytes(bad)
            _every_loader(run, target)
            tried += 1
            assert not marker.exists(), f"a loader ran the payload planted in {target.name}"
    assert tried >= 20
    capsys.readouterr()


FORBIDDEN = {("pickle", "load"), ("pickle", "loads"), ("pickle", "Unpickler"),
             ("marshal", "load"), ("marshal", "loads"), ("cloudpickle", "load"),
             ("cloudpickle", "loads"), ("dill", "load"), ("dill", "loads"),
             ("joblib", "load"), ("shelve", "open"), ("pd", "read_pickle"),
             ("pandas", "read_pickle"), ("pd", "read_hdf"), ("pandas", "read_hdf"),
             ("pd", "HDFStore"), ("pandas", "HDFStore"), ("tables", "open_file"),
             ("yaml", "load"), ("yaml", "unsafe_load"), ("torch", "load")}


def test_no_code_executing_loader_in_the_package():
    """No module of src/ calls a loader that can run code from a file (pickle and friends,
    PyTables/pandas HDF5, which unpickle attributes, yaml.load, eval/exec), and every np.load
    passes allow_pickle=False."""
    found = []
    for path in sorted(SRC.rglob("*.py")):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Call):
                f = node.func
                if isinstance(f, ast.Name) and f.id in ("eval", "exec"):
                    found.append(f"{path.name}:{node.lineno} {f.id}")
                if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name):
                    key = (f.value.id, f.attr)
                    if key in FORBIDDEN:
                        found.append(f"{path.name}:{node.lineno} {key[0]}.{key[1]}")
                    if key in (("np", "load"), ("numpy", "load")):
                        kw = {k.arg: k.value for k in node.keywords}
                        ok = isinstance(kw.get("allow_pickle"), ast.Constant) and \
                            kw["allow_pickle"].value is False
                        if not ok:
                            found.append(f"{path.name}:{node.lineno} np.load without "
                                         f"allow_pickle=False")
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                mods = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                    [node.module or ""]
                for m in mods:
                    if m.split(".")[0] in ("pickle", "marshal", "dill", "shelve", "tables"):
                        found.append(f"{path.name}:{node.lineno} imports {m}")
    assert not found, found


@pytest.mark.parametrize("name", ["checkpoint.vfdata"])
def test_tampered_checkpoint_is_one_line_exit_2(tmp_path, name, capsys):
    from voidfabric.cli import main

    run = _folder(tmp_path)
    p = run / name
    data = bytearray(p.read_bytes())
    k = data.find(b'"cycle": 1')
    data[k + 9] = ord("7")  # same length, valid zip CRC is now wrong
    p.write_bytes(bytes(data))
    assert main(["resume", str(run), "--no-progress"]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if "error" in line]
    assert len(err) == 1 and name in err[0] and "CRC" in err[0]
