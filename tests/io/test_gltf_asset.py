"""Whole glTF assets: decoding, the node hierarchy, and the rewrite with new skin weights.

Oracles: the arrays the synthetic builder (tests/io/gltf_assets.py, written from the specification)
stored; tests/io/gltf_check.py's independent decoder on fox and robot; trimesh's scene graph for the
robot's rigid parts (when installed); the weights as :func:`skin_weights` packs them; a
canonical form of the document written here (every accessor reference replaced by its decoded data,
every image by its bytes) that must be equal before and after a rewrite; the Khronos glTF-Validator.
"""
from __future__ import annotations

import base64
import copy
import hashlib
import json
import os
import struct
import urllib.parse
import warnings
from pathlib import Path

import numpy as np
import pytest

from bbweights.errors import FormatError, InputError
from bbweights.io.gltf import WEIGHT_TYPES, skin_weights
from bbweights.io.gltf_asset import GltfAsset

from ..conftest import shared_file
from . import gltf_assets
from .gltf_check import accessor as check_accessor
from .gltf_check import read_gltf, validate

KINDS = ("glb", "gltf-embedded", "gltf-external")


def quiet_read(path) -> GltfAsset:
    return GltfAsset.read(path)


def skinned(asset: GltfAsset) -> list:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)   # the synthetic points primitive
        return asset.skinned_primitives()


@pytest.fixture(scope="module")
def synth():
    return gltf_assets.build()


@pytest.fixture(scope="module")
def synth_files(synth, tmp_path_factory):
    folder = tmp_path_factory.mktemp("synthetic")
    return {kind: gltf_assets.write(synth, folder, kind) for kind in KINDS}


# ---------------------------------------------------------------------- decoding

@pytest.mark.parametrize("kind", KINDS)
def test_synthetic_decodes_to_the_builders_arrays(synth, synth_files, kind):
    asset = GltfAsset.read(synth_files[kind])
    assert asset.binary == (kind == "glb")
    with pytest.warns(UserWarning, match=r"mesh 'meshA' primitive 2 \(node 5 'bodyA'\) is made of points"):
        prims = asset.skinned_primitives()
    ex = synth.expected
    assert [(p.node, p.mesh, p.primitive, p.skin) for p in prims] == [
        (e["node"], e["mesh"], e["primitive"], e["skin"]) for e in ex["skinned"]]
    for p, e in zip(prims, ex["skinned"]):
        # float32 storage of the positions and morph displacement
        np.testing.assert_allclose(p.positions, e["positions"], atol=1e-6, err_msg=p.label)
        np.testing.assert_array_equal(p.triangles, e["triangles"], err_msg=p.label)
        np.testing.assert_array_equal(p.joints, e["joints"], err_msg=p.label)
        np.testing.assert_allclose(p.weights, e["weights"], rtol=0, atol=1e-7, err_msg=p.label)
        assert p.n_joints == len(asset.skins[p.skin].joints)
    # strip and fan converted, sparse substitution applied, quantized shorts as integers
    assert prims[1].positions.max() == 2000
    (rigid,) = asset.rigid_primitives()
    np.testing.assert_allclose(rigid.positions, ex["rigid"]["positions"], atol=1e-12)
    np.testing.assert_allclose(rigid.world, ex["rigid"]["world"], atol=1e-12)
    np.testing.assert_array_equal(rigid.triangles, ex["rigid"]["triangles"])
    for index, values in ex["accessors"].items():
        np.testing.assert_allclose(asset.accessor(index), values.reshape(len(values), -1), atol=1e-7,
                                   err_msg=f"accessor {index}")


def test_synthetic_hierarchy_and_skins(synth, synth_files):
    asset = GltfAsset.read(synth_files["glb"])
    ex = synth.expected
    np.testing.assert_array_equal(asset.parents, ex["parents"])
    np.testing.assert_array_equal(asset.in_scene, ex["in_scene"])
    np.testing.assert_allclose(asset.global_matrices(), ex["globals"], atol=1e-12)
    assert asset.node_names[:3] == ["root", "hip", "knee"]
    assert [s.name for s in asset.skins] == ["skinA", "skinB", "hiddenSkin"]
    np.testing.assert_array_equal(asset.skins[1].joints, [2, 4, 1])
    for skin, ibm in zip(asset.skins, ex["ibm"]):
        np.testing.assert_allclose(skin.inverse_bind, ibm, atol=1e-12)
    # the skinned node outside the default scene (node 8) is not read
    assert 8 not in [p.node for p in skinned(asset)]
    # dense weights: every set scattered to its skin joint
    p0 = skinned(asset)[0]
    W = p0.dense_weights()
    for v in range(len(W)):
        expected = np.zeros(3)
        for j, w in zip(ex["skinned"][0]["joints"][v], ex["skinned"][0]["weights"][v]):
            expected[j] += w
        np.testing.assert_allclose(W[v], expected, atol=1e-12)


def test_accessor_returns_copies_and_checks_its_index(synth_files):
    asset = GltfAsset.read(synth_files["glb"])
    a = asset.accessor(0)
    a[:] = 0
    assert np.any(asset.accessor(0) != 0)
    with pytest.raises(InputError, match="accessor index"):
        asset.accessor(len(asset.document["accessors"]))


@pytest.mark.parametrize("name", ["fox.glb", "robot-expressive.glb"])
def test_real_assets_match_the_independent_decoder(name):
    path = shared_file(name)
    asset = GltfAsset.read(path)
    doc, buf = read_gltf(path)
    for i, acc in enumerate(doc["accessors"]):
        if "sparse" in acc or "bufferView" not in acc:
            continue
        theirs = check_accessor(doc, buf, i)
        ours = asset.accessor(i)
        np.testing.assert_array_equal(ours, theirs.astype(ours.dtype), err_msg=f"accessor {i}")
    for p in asset.skinned_primitives():
        prim = doc["meshes"][p.mesh]["primitives"][p.primitive]
        np.testing.assert_array_equal(p.positions, check_accessor(doc, buf, prim["attributes"]["POSITION"]))
        n = len(p.positions)
        indices = check_accessor(doc, buf, prim["indices"]).ravel() if "indices" in prim else np.arange(n)
        np.testing.assert_array_equal(p.triangles, indices.reshape(-1, 3))
        np.testing.assert_array_equal(p.weights, check_accessor(doc, buf, prim["attributes"]["WEIGHTS_0"]))
        assert doc["nodes"][p.node]["skin"] == p.skin


def test_robot_layout():
    asset = GltfAsset.read(shared_file("robot-expressive.glb"))
    prims = asset.skinned_primitives()
    assert [p.node_name for p in prims] == ["HandR_1", "HandR_2", "HandL_1", "HandL_2"]
    assert [p.skin for p in prims] == [0, 1, 2, 3]
    assert all(len(s.joints) == 43 for s in asset.skins)
    rigid = asset.rigid_primitives()
    assert len(rigid) == 15
    heads = [r for r in rigid if r.node_name.startswith("Head_")]
    assert heads and all(r.targets.shape[0] == 3 for r in heads)


def test_robot_rigid_parts_match_trimesh():
    trimesh = pytest.importorskip("trimesh", reason="trimesh's scene graph is the oracle here")
    path = shared_file("robot-expressive.glb")
    scene = trimesh.load(str(path), force="scene")
    asset = GltfAsset.read(path)
    by_name = {r.node_name: r for r in asset.rigid_primitives()}
    checked = 0
    for node in scene.graph.nodes_geometry:
        T, geometry = scene.graph[node]
        if node not in by_name:
            continue
        V = trimesh.transform_points(scene.geometry[geometry].vertices, T)
        np.testing.assert_allclose(by_name[node].world, V, atol=1e-9, err_msg=node)
        checked += 1
    assert checked == 15


# ---------------------------------------------------------------------- the rewrite

def file_digest(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def canonical(asset: GltfAsset, drop: set) -> dict:
    """The document with each accessor reference replaced by (its JSON less storage, its decoded data),
    each image by its bytes, storage arrays (accessors, bufferViews, buffers) removed, and the
    attributes named in ``drop`` ((mesh, primitive, name)) left out."""
    doc = copy.deepcopy(asset.document)
    folder = Path(asset.path).parent

    def acc(i):
        a = {k: v for k, v in asset.document["accessors"][i].items() if k not in ("bufferView", "byteOffset", "sparse")}
        data = asset.accessor(i)
        a["data"] = [str(data.dtype), list(data.shape), hashlib.sha256(data.tobytes()).hexdigest()]
        return a

    for m, mesh in enumerate(doc.get("meshes", [])):
        for p, prim in enumerate(mesh["primitives"]):
            prim["attributes"] = {k: acc(v) for k, v in prim["attributes"].items() if (m, p, k) not in drop}
            if "indices" in prim:
                prim["indices"] = acc(prim["indices"])
            prim["targets"] = [{k: acc(v) for k, v in t.items()} for t in prim.get("targets", [])]
    for skin in doc.get("skins", []):
        if "inverseBindMatrices" in skin:
            skin["inverseBindMatrices"] = acc(skin["inverseBindMatrices"])
    for anim in doc.get("animations", []):
        for s in anim["samplers"]:
            s["input"], s["output"] = acc(s["input"]), acc(s["output"])
    for image in doc.get("images", []):
        if "bufferView" in image:
            view = asset.document["bufferViews"][image.pop("bufferView")]
            start = view.get("byteOffset", 0)
            data = asset.buffers[view["buffer"]][start:start + view["byteLength"]]
        elif image["uri"].startswith("data:"):
            data = base64.b64decode(image["uri"].partition(",")[2])
        else:
            data = (folder / urllib.parse.unquote(image["uri"])).read_bytes()
        image.pop("uri", None)
        image.pop("mimeType", None)   # a data URI moved into a GLB's buffer gets one
        image["bytes"] = hashlib.sha256(data).hexdigest()
    for key in ("accessors", "bufferViews", "buffers"):
        doc.pop(key, None)
    return doc


def skin_attrs(doc: dict, mesh: int, prim: int) -> set:
    return {(mesh, prim, k) for k in doc["meshes"][mesh]["primitives"][prim]["attributes"]
            if k.startswith(("JOINTS_", "WEIGHTS_"))}


def new_weights(asset: GltfAsset, seed: int) -> list:
    """Random weights, peaked so that the top few dominate, one array per skinned primitive."""
    rng = np.random.default_rng(seed)
    return [rng.random((len(p.positions), p.n_joints)) ** 6 + 1e-3 for p in skinned(asset)]


# (input, output extension, influences, weight type): every rewrite the validator sees.
REWRITES = {
    "glb-4": ("glb", ".glb", 4, "unsigned_short"),
    "glb-8-to-gltf": ("glb", ".gltf", 8, "unsigned_byte"),
    "embedded-2": ("gltf-embedded", ".gltf", 2, "float"),
    "external-6": ("gltf-external", ".gltf", 6, "unsigned_short"),
    "external-4-elsewhere": ("gltf-external", ".gltf", 4, "unsigned_byte"),
    "external-to-glb": ("gltf-external", ".glb", 4, "float"),
    "fox-4": ("fox.glb", ".glb", 4, "unsigned_short"),
    "fox-8": ("fox.glb", ".gltf", 8, "unsigned_byte"),
    "robot-4": ("robot-expressive.glb", ".glb", 4, "float"),
    "robot-5": ("robot-expressive.glb", ".glb", 5, "unsigned_short"),
}


@pytest.fixture(scope="module")
def rewrites(synth_files, tmp_path_factory):
    """name -> (input asset, weights, report, output asset, input digests before)."""
    out = {}
    for name, (source, ext, influences, weight_type) in REWRITES.items():
        path = synth_files[source] if source in synth_files else shared_file(source)
        asset = GltfAsset.read(path)
        beside = [Path(path).parent / f for f in (gltf_assets.EXTERNAL_BIN, gltf_assets.EXTERNAL_IMAGE)]
        inputs = [Path(asset.path)] + [f for f in beside if f.exists()]
        before = {str(p): file_digest(p) for p in inputs}
        folder = tmp_path_factory.mktemp(name) if name.endswith("elsewhere") or source not in synth_files \
            else Path(path).parent
        W = new_weights(asset, seed=len(out))
        report = asset.write_skin_weights(folder / f"out-{name}{ext}", W, influences=influences,
                                          weight_type=weight_type)
        out[name] = (asset, W, report, GltfAsset.read(report.path), before)
    return out


@pytest.mark.parametrize("name", REWRITES)
def test_rewrite_stores_the_packed_weights(rewrites, name):
    asset, W, report, back, _ = rewrites[name]
    _, _, influences, weight_type = REWRITES[name]
    one = WEIGHT_TYPES[weight_type][1]
    assert report.primitives == [p.label for p in skinned(asset)]
    for i, (p, q, w) in enumerate(zip(skinned(asset), skinned(back), W)):
        J, Q, dropped = skin_weights(w, influences, weight_type)
        np.testing.assert_array_equal(q.joints, J, err_msg=p.label)
        np.testing.assert_allclose(q.weights, Q / (one or 1.0), rtol=0, atol=0 if one else 1e-7, err_msg=p.label)
        assert report.sets[i] == J.shape[1] // 4 == q.sets
        assert report.max_dropped[i] == pytest.approx(dropped)
        prim = back.document["meshes"][q.mesh]["primitives"][q.primitive]["attributes"]
        assert sorted(k for k in prim if k.startswith("JOINTS_")) == [f"JOINTS_{s}" for s in range(q.sets)]
        if one:
            assert back.document["accessors"][prim["WEIGHTS_0"]]["normalized"] is True
    # the independent decoder reads the same weights (it reads .glb and data-URI .gltf)
    if report.buffer_path is None:
        doc, buf = read_gltf(report.path)
        for q in skinned(back):
            attrs = doc["meshes"][q.mesh]["primitives"][q.primitive]["attributes"]
            theirs = np.hstack([check_accessor(doc, buf, attrs[f"WEIGHTS_{s}"]) for s in range(q.sets)])
            np.testing.assert_allclose(q.weights, theirs, atol=1e-12)


@pytest.mark.parametrize("name", REWRITES)
def test_rewrite_keeps_everything_else(rewrites, name):
    asset, _, report, back, before = rewrites[name]
    drop = set()
    for p in skinned(asset):
        drop |= skin_attrs(asset.document, p.mesh, p.primitive) | skin_attrs(back.document, p.mesh, p.primitive)
    assert canonical(back, drop) == canonical(asset, drop)
    # the other accessors' stored bytes are untouched: everything decodes alike, so check one raw view
    assert back.document["asset"] == asset.document["asset"]
    for path, digest in before.items():
        assert file_digest(path) == digest, f"{path} was modified"
    assert report.bytes_added > 0


def test_rewrite_reuses_and_removes_freed_objects(rewrites):
    # the synthetic p0 had two weight sets; with 4 influences one set is left: two accessors fewer
    asset, _, _, back, _ = rewrites["glb-4"]
    assert len(back.document["accessors"]) == len(asset.document["accessors"]) - 2
    # views: p0 drops two; mesh B's sparse weights (base, sparse indices, sparse values) become one
    assert len(back.document["bufferViews"]) == len(asset.document["bufferViews"]) - 4
    # fox: one set before and after, in the same accessor slots
    fox, _, _, fox_back, _ = rewrites["fox-4"]
    attrs = fox.document["meshes"][0]["primitives"][0]["attributes"]
    assert fox_back.document["meshes"][0]["primitives"][0]["attributes"] == attrs
    assert len(fox_back.document["accessors"]) == len(fox.document["accessors"])


def test_external_buffer_goes_beside_the_output(rewrites, synth_files):
    _, _, report, back, _ = rewrites["external-4-elsewhere"]
    assert report.buffer_path == str(Path(report.path).with_suffix(".bin"))
    assert back.document["buffers"][0]["uri"] == urllib.parse.quote(Path(report.buffer_path).name)
    image = back.document["images"][2]["uri"]
    assert (Path(report.path).parent / urllib.parse.unquote(image)).resolve() == \
        (synth_files["gltf-external"].parent / gltf_assets.EXTERNAL_IMAGE).resolve()
    _, _, report, back, _ = rewrites["external-to-glb"]
    assert report.buffer_path is None and back.binary and "uri" not in back.document["buffers"][0]


def validator_codes(report: dict) -> tuple[set, int]:
    issues = report["issues"]
    codes = {m["code"] for m in issues["messages"] if m["severity"] <= 1}
    unused = sum(m["code"] == "UNUSED_OBJECT" for m in issues["messages"])
    return codes, unused


def test_validator_finds_nothing_new(rewrites):
    names = list(rewrites)
    inputs = [rewrites[n][0].path for n in names]
    outputs = [rewrites[n][2].path for n in names]
    reports = validate(inputs + outputs)
    for name, before, after in zip(names, reports[:len(names)], reports[len(names):]):
        codes_in, unused_in = validator_codes(before)
        codes_out, unused_out = validator_codes(after)
        assert after["issues"]["numErrors"] == 0, (name, after["issues"]["messages"][:5])
        assert codes_out <= codes_in, (name, codes_out - codes_in)
        assert unused_out <= unused_in, name


def test_rewrite_of_a_shared_mesh_needs_one_set_of_weights(synth, tmp_path):
    doc = copy.deepcopy(synth.document)
    doc["nodes"].append({"name": "bodyB2", "mesh": 1, "skin": 1})
    doc["scenes"][0]["nodes"].append(len(doc["nodes"]) - 1)
    path = tmp_path / "shared.glb"
    path.write_bytes(gltf_assets.glb_bytes(doc, synth.buffer))
    (tmp_path / gltf_assets.EXTERNAL_IMAGE).write_bytes(synth.image)
    asset = GltfAsset.read(path)
    W = new_weights(asset, 7)
    W[-1] = W[3] * 2  # node 6's weights, the same once renormalised
    report = asset.write_skin_weights(tmp_path / "same.glb", W)
    back = GltfAsset.read(report.path)
    a, b = skinned(back)[-2:]
    assert back.document["meshes"][1]["primitives"][0]["attributes"] == \
        back.document["meshes"][a.mesh]["primitives"][0]["attributes"]
    np.testing.assert_array_equal(a.weights, b.weights)
    W[-1] = new_weights(asset, 8)[-1]
    with pytest.raises(InputError, match="shared with node 6"):
        asset.write_skin_weights(tmp_path / "different.glb", W)
    assert not (tmp_path / "different.glb").exists()


# ---------------------------------------------------------------------- bad input

def glb_parts(path):
    data = Path(path).read_bytes()
    json_len = struct.unpack_from("<I", data, 12)[0]
    return data, json.loads(data[20:20 + json_len]), data[20 + json_len + 8:]


@pytest.mark.parametrize("damage, match", [
    (lambda d: b"glTX" + d[4:], "magic"),
    (lambda d: d[:-10], "truncated GLB"),
    (lambda d: d[:12] + struct.pack("<I", struct.unpack_from("<I", d, 12)[0] + 8) + d[16:],
     "chunk lengths do not add up"),
    (lambda d: d[:8] + struct.pack("<I", 11) + d[12:], "truncated GLB|trailing"),
    (lambda d: d[:20] + b"{" * 4 + d[24:], "JSON chunk does not parse"),
])
def test_broken_containers(synth_files, tmp_path, damage, match):
    bad = tmp_path / "bad.glb"
    bad.write_bytes(damage(Path(synth_files["glb"]).read_bytes()))
    with pytest.raises(FormatError, match=match) as err:
        GltfAsset.read(bad)
    assert str(bad) in str(err.value) and "\n" not in str(err.value)


def test_bad_json(tmp_path):
    bad = tmp_path / "bad.gltf"
    bad.write_text('{"asset": {"version": "2.0"}')
    with pytest.raises(FormatError, match="neither GLB nor JSON"):
        GltfAsset.read(bad)
    bad.write_text('{"asset": {"version": "1.0"}}')
    with pytest.raises(FormatError, match="not glTF 2.0"):
        GltfAsset.read(bad)


def write_doc(synth, tmp_path, edit, name="edited.glb") -> Path:
    doc = copy.deepcopy(synth.document)
    edit(doc)
    path = tmp_path / name
    path.write_bytes(gltf_assets.glb_bytes(doc, synth.buffer))
    (tmp_path / gltf_assets.EXTERNAL_IMAGE).write_bytes(synth.image)
    return path


@pytest.mark.parametrize("extension", ["KHR_draco_mesh_compression", "EXT_meshopt_compression", "EXT_unknown_thing"])
def test_required_extensions_not_decoded(synth, tmp_path, extension):
    path = write_doc(synth, tmp_path, lambda d: d["extensionsRequired"].append(extension))
    with pytest.raises(FormatError, match=extension):
        GltfAsset.read(path)


def test_required_extensions_that_do_not_touch_geometry(synth, tmp_path):
    path = write_doc(synth, tmp_path, lambda d: d["extensionsRequired"].extend(
        ["KHR_materials_emissive_strength", "KHR_texture_transform"]))
    assert len(skinned(GltfAsset.read(path))) == 4


def test_missing_external_buffer_and_broken_data_uri(synth_files, tmp_path):
    doc = json.loads(Path(synth_files["gltf-external"]).read_text())
    doc["buffers"][0]["uri"] = "nowhere.bin"
    path = tmp_path / "missing.gltf"
    path.write_text(json.dumps(doc))
    with pytest.raises(FormatError, match="nowhere.bin"):
        GltfAsset.read(path)
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64,@@@not base64"
    path.write_text(json.dumps(doc))
    with pytest.raises(FormatError, match="broken data URI"):
        GltfAsset.read(path)
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(b"short").decode()
    path.write_text(json.dumps(doc))
    with pytest.raises(FormatError, match="byteLength"):
        GltfAsset.read(path)


def test_accessor_outside_its_buffer(synth, tmp_path):
    def long_view(d):
        d["bufferViews"][0]["byteLength"] = 10 ** 6
    with pytest.raises(FormatError, match="bufferViews\\[0\\]"):
        GltfAsset.read(write_doc(synth, tmp_path, long_view, "view.glb"))   # view 0 holds the IBMs

    def long_accessor(d):
        pos = d["meshes"][0]["primitives"][0]["attributes"]["POSITION"]
        d["accessors"][pos]["count"] = 1000
    asset = GltfAsset.read(write_doc(synth, tmp_path, long_accessor, "acc.glb"))
    with pytest.raises(FormatError, match="outside its buffer view"):
        skinned(asset)


def test_no_skin(synth, tmp_path):
    def unskin(d):
        for node in d["nodes"]:
            node.pop("skin", None)
        d.pop("skins")
    asset = GltfAsset.read(write_doc(synth, tmp_path, unskin))
    with pytest.raises(InputError, match="has no skin.*bbw weights MESH --handles RIG.tgf"):
        asset.skinned_primitives()
    with pytest.warns(UserWarning, match="made of points"):
        assert len(asset.rigid_primitives()) == 4 + 1     # mesh A's triangle primitives, the prop


def test_bad_skins(synth, tmp_path):
    def zero_ibm(d):
        d["accessors"].append({"componentType": 5126, "count": 3, "type": "MAT4"})   # no view: zeros
        d["skins"][0]["inverseBindMatrices"] = len(d["accessors"]) - 1
    with pytest.raises(InputError, match="skin 0 'skinA'.*joint 0.*not invertible"):
        GltfAsset.read(write_doc(synth, tmp_path, zero_ibm))

    def bad_joint(d):
        d["skins"][1]["joints"] = [2, 99]
    with pytest.raises(InputError, match="skin 1 'skinB'.*node indices"):
        GltfAsset.read(write_doc(synth, tmp_path, bad_joint))


def test_bad_hierarchy(synth, tmp_path):
    def cycle(d):
        d["nodes"][4]["children"] = [0]
        d["scenes"][0]["nodes"] = [5, 6]
    with pytest.raises(FormatError, match="cycle"):
        GltfAsset.read(write_doc(synth, tmp_path, cycle))

    def two_parents(d):
        d["nodes"][5]["children"] = [4]
    with pytest.raises(FormatError, match="two parents"):
        GltfAsset.read(write_doc(synth, tmp_path, two_parents))


def test_bad_write_arguments(synth_files, tmp_path):
    path = synth_files["gltf-external"]
    asset = GltfAsset.read(path)
    W = new_weights(asset, 3)
    out = tmp_path / "out.glb"
    with pytest.raises(InputError, match="input file"):
        asset.write_skin_weights(path, W)
    with pytest.raises(InputError, match="input file"):
        asset.write_skin_weights(Path(path).parent / gltf_assets.EXTERNAL_IMAGE, W)
    with pytest.raises(InputError, match="path must end in .glb or .gltf"):
        asset.write_skin_weights(tmp_path / "out.obj", W)
    with pytest.raises(InputError, match="list of 4 arrays"):
        asset.write_skin_weights(out, W[:3])
    with pytest.raises(InputError, match=r"weights\[1\].*shape \(6, 3\)"):
        asset.write_skin_weights(out, [W[0], W[1][:, :2], W[2], W[3]])
    zero = [w.copy() for w in W]
    zero[2][1] = 0
    with pytest.raises(InputError, match=r"weights\[2\].*vertex 1 has no positive weight"):
        asset.write_skin_weights(out, zero)
    with pytest.raises(InputError, match="weight_type"):
        asset.write_skin_weights(out, W, weight_type="half")
    with pytest.raises(InputError, match="influences"):
        asset.write_skin_weights(out, W, influences=0)
    assert not out.exists()
    assert sorted(os.listdir(tmp_path)) == []
    # the output's own buffer name may not be an input file either
    with pytest.raises(InputError, match="input file"):
        asset.write_skin_weights(Path(path).parent / (Path(gltf_assets.EXTERNAL_BIN).stem + ".gltf"), W)


def test_unknown_extensions_keep_old_objects(synth, tmp_path):
    """An extension that might hold accessor indices: nothing is renumbered, new data is appended."""
    def unknown(d):
        d["extensionsUsed"].append("EXT_unknown_thing")
        d["nodes"][0]["extensions"] = {"EXT_unknown_thing": {"accessor": 3}}
    asset = GltfAsset.read(write_doc(synth, tmp_path, unknown))
    report = asset.write_skin_weights(tmp_path / "out.glb", new_weights(asset, 4), influences=4)
    back = GltfAsset.read(report.path)
    assert len(back.document["accessors"]) == len(asset.document["accessors"]) + 2 * sum(report.sets)
    assert back.document["accessors"][:len(asset.document["accessors"])] == asset.document["accessors"]
    assert back.document["nodes"][0]["extensions"] == {"EXT_unknown_thing": {"accessor": 3}}
    drop = set()
    for p in skinned(asset):
        drop |= skin_attrs(asset.document, p.mesh, p.primitive) | skin_attrs(back.document, p.mesh, p.primitive)
    assert canonical(back, drop) == canonical(asset, drop)


def test_draco_primitives_are_read_from_their_fallback_but_not_rewritten(synth, tmp_path):
    def draco(d):
        d["extensionsUsed"].append("KHR_draco_mesh_compression")
        d["meshes"][1]["primitives"][0]["extensions"] = {
            "KHR_draco_mesh_compression": {"bufferView": 0, "attributes": {"POSITION": 0}}}
    asset = GltfAsset.read(write_doc(synth, tmp_path, draco))
    np.testing.assert_array_equal(skinned(asset)[3].weights, synth.expected["skinned"][3]["weights"].astype(np.float32))
    with pytest.raises(FormatError, match="mesh 'meshB' primitive 0.*Draco-compressed"):
        asset.write_skin_weights(tmp_path / "out.glb", new_weights(asset, 5))
    assert not (tmp_path / "out.glb").exists()


def test_accessors_shared_with_a_primitive_left_alone_stay(synth, tmp_path):
    """Mesh 3 (node 8, outside the default scene, not rewritten) shares mesh 1's weight accessors:
    they keep their data for it, and mesh 1 gets new ones."""
    def share(d):
        d["meshes"][3]["primitives"][0]["attributes"] = dict(d["meshes"][1]["primitives"][0]["attributes"])
        d["nodes"][8]["skin"] = 1
    asset = GltfAsset.read(write_doc(synth, tmp_path, share))
    report = asset.write_skin_weights(tmp_path / "out.glb", new_weights(asset, 9), influences=4)
    back = GltfAsset.read(report.path)
    old = asset.document["meshes"][3]["primitives"][0]["attributes"]
    kept = back.document["meshes"][3]["primitives"][0]["attributes"]
    new = back.document["meshes"][1]["primitives"][0]["attributes"]
    assert kept["WEIGHTS_0"] != new["WEIGHTS_0"] and kept["JOINTS_0"] != new["JOINTS_0"]
    for name in ("JOINTS_0", "WEIGHTS_0"):
        np.testing.assert_array_equal(back.accessor(kept[name]), asset.accessor(old[name]))
    drop = set()
    for p in skinned(asset):
        drop |= skin_attrs(asset.document, p.mesh, p.primitive) | skin_attrs(back.document, p.mesh, p.primitive)
    assert canonical(back, drop) == canonical(asset, drop)


# ---------------------------------------------------------------------------- documents of the wrong types
def decode_everything(path) -> GltfAsset:
    """Read the asset and decode what rebinding reads: accessors, skinned and rigid primitives, globals."""
    asset = GltfAsset.read(path)
    for i in range(len(asset.document.get("accessors", []))):
        asset.accessor(i)
    skinned(asset)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        asset.rigid_primitives()
    asset.global_matrices()
    return asset


def _zeros_ibm(d):
    d["accessors"].append({"componentType": 5126, "count": 10**12, "type": "MAT4"})   # no view: 64 TB of zeros
    d["skins"][0]["inverseBindMatrices"] = len(d["accessors"]) - 1


def _set(*keys_value):
    *keys, last, value = keys_value

    def edit(d):
        for k in keys:
            d = d[k]
        d[last] = value
    return edit


@pytest.mark.parametrize("edit, match", [
    # Before: TypeError / ValueError / OverflowError / MemoryError out of the tree, or an InputError
    # blaming the caller for an index the file holds.
    (_set("nodes", 1, "translation", {"x": 1}),
     r"nodes\[1\]\.translation must be an array of 3 numbers, got \{'x': 1\}"),
    (_set("nodes", 3, "matrix", [1, 2]), r"nodes\[3\]\.matrix must be an array of 16 numbers, got \[1, 2\]"),
    (_set("nodes", 1, "rotation", [0, 0, 0, 2**1100]), r"nodes\[1\]\.rotation must be an array of 4 numbers"),
    (_set("scenes", 0, "nodes", [2**64]), r"scenes\[0\]\.nodes must be an array of indices into the 10 nodes"),
    (_set("meshes", 0, "primitives", 0, "indices", "x"),
     r"meshes\[0\]\.primitives\[0\]\.indices must be an index into the \d+ accessors, got 'x'"),
    (_set("meshes", 0, "primitives", 0, "attributes", "POSITION", True),
     r"meshes\[0\]\.primitives\[0\]\.attributes\.POSITION must be an index into the \d+ accessors, got True"),
    (_set("extensionsRequired", 5), "extensionsRequired must be an array of strings, got 5"),
    (_zeros_ibm, r"accessors\[\d+\]\.count must be at most \d+ for an accessor without a bufferView"),
    (_set("meshes", 0, "primitives", 0, "targets", 0, "POSITION", 12),
     r"mesh 'meshA' primitive 0 .*: morph target 0 POSITION must be 8 VEC3 like the primitive's, got 6 rows"),
    # Before: read without a word, floats cast to indices.
    (_set("meshes", 1, "primitives", 0, "attributes", "JOINTS_0", 26),
     r"mesh 'meshB' primitive 0: JOINTS_0 must hold unsigned integers, got a float64 accessor"),
    (_set("meshes", 1, "primitives", 0, "indices", 35),
     r"mesh 'meshB' primitive 0 .*: its indices must be unsigned integers, got a float64 accessor"),
])
def test_documents_of_the_wrong_types_are_format_errors(synth, tmp_path, edit, match):
    path = write_doc(synth, tmp_path, edit)
    with pytest.raises(FormatError, match=match) as info:
        decode_everything(path)
    assert info.value.path == str(path) and "\n" not in str(info.value)


def test_a_name_that_is_not_a_string_is_replaced(synth, tmp_path):
    asset = GltfAsset.read(write_doc(synth, tmp_path, _set("nodes", 0, "name", 5)))
    assert asset.node_names[0] == "node 0" and asset.node_names[1] == "hip"


@pytest.mark.parametrize("body", ['{"asset": {"version": "2.0"}, "x": ' + "1" * 5000 + "}",  # ValueError before
                                  "[" * 100_000])                                            # RecursionError before
def test_json_python_cannot_hold_is_a_format_error(synth, tmp_path, body):
    (tmp_path / "a.gltf").write_text(body)
    with pytest.raises(FormatError, match="neither GLB nor JSON"):
        GltfAsset.read(tmp_path / "a.gltf")
    text = body.encode() + b" " * (-len(body) % 4)
    chunk = struct.pack("<I4s", len(text), b"JSON") + text
    (tmp_path / "a.glb").write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(chunk)) + chunk)
    with pytest.raises(FormatError, match="JSON chunk does not parse"):
        GltfAsset.read(tmp_path / "a.glb")


@pytest.mark.parametrize("path", [["a.glb"], {"a": 1}, None])
def test_a_path_of_the_wrong_type_is_an_input_error(synth_files, tmp_path, path):
    with pytest.raises(InputError, match=f"path must be a file path .*got {type(path).__name__}"):
        GltfAsset.read(path)
    asset = quiet_read(synth_files["glb"])
    with pytest.raises(InputError, match=f"got {type(path).__name__}"):
        asset.write_skin_weights(path, [p.dense_weights() for p in skinned(asset)])
