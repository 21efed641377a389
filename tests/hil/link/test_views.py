"""The sim/views payload: an npz archive of the scene's disk views, every array checked on receipt."""
import io
import zipfile

import numpy as np
import pytest

from hil.link import views as views_module
from hil.link.fields import PayloadError
from hil.link.views import SceneViews, decode_views, encode_views


def sample(k: int = 2, j: int = 3, n: int = 16) -> SceneViews:
    rng = np.random.default_rng(0)
    box = np.full((k, j, 4), np.nan, np.float32)
    visible = np.zeros((k, j), bool)
    box[0, 1] = [1.0, 2.0, 10.0, 16.0]
    box[1, 2] = [0.0, 0.0, 16.0, 5.5]
    visible[0, 1] = visible[1, 2] = True
    return SceneViews(12345, rng.integers(0, 256, (k, j, n, n, 3), dtype=np.uint8), box, visible)


def archive(**arrays) -> bytes:
    out = io.BytesIO()
    np.savez(out, **arrays)
    return out.getvalue()


def fields(views: SceneViews) -> dict:
    return {"version": np.int64(1), "scene_seed": np.int64(views.scene_seed), "rgb": views.rgb,
            "box": views.box, "visible": views.visible}


def test_round_trip_keeps_every_array_bit_for_bit():
    views = sample()
    back = decode_views(encode_views(views))
    assert back.scene_seed == 12345 and back.grid == (2, 3) and back.size_px == 16
    assert np.array_equal(back.rgb, views.rgb) and back.rgb.dtype == np.uint8
    assert np.array_equal(back.box, views.box, equal_nan=True) and back.box.dtype == np.float32
    assert np.array_equal(back.visible, views.visible)
    paper = SceneViews(7, np.zeros((6, 30, 84, 84, 3), np.uint8), np.full((6, 30, 4), np.nan, np.float32),
                       np.zeros((6, 30), bool))
    assert decode_views(encode_views(paper)).rgb.shape == (6, 30, 84, 84, 3)


@pytest.mark.parametrize("change, field", [
    (lambda f: f.update(rgb=f["rgb"].astype(np.int16)), "rgb"),
    (lambda f: f.update(rgb=f["rgb"][:, :, :, :8]), "rgb"),                  # not square
    (lambda f: f.update(rgb=f["rgb"][..., :2]), "rgb"),
    (lambda f: f.update(box=f["box"].astype(np.float64)), "box"),
    (lambda f: f.update(box=f["box"].astype(">f4")), "box"),                 # big-endian
    (lambda f: f.update(box=f["box"][:1]), "box"),
    (lambda f: f.update(visible=f["visible"].astype(np.uint8)), "visible"),
    (lambda f: f.update(visible=f["visible"][:, :2]), "visible"),
    (lambda f: f["box"].__setitem__((0, 0), [1, 1, 2, 2]), "box[0,0]"),       # a box where not visible
    (lambda f: f["box"].__setitem__((0, 1, 3), np.nan), "box[0,1]"),          # part NaN where visible
    (lambda f: f["box"].__setitem__((1, 2), [0, 0, 17, 5]), "box[1,2]"),      # outside the view
    (lambda f: f["box"].__setitem__((1, 2), [5, 0, 5, 5]), "box[1,2]"),       # no area
    (lambda f: f.update(version=np.int64(2)), "version"),
    (lambda f: f.update(version=np.float64(1)), "version"),
    (lambda f: f.update(scene_seed=np.int64(-1)), "scene_seed"),
    (lambda f: f.update(scene_seed=np.array([1, 2])), "scene_seed"),
    (lambda f: f.pop("visible"), "visible"),
    (lambda f: f.update(extra=np.zeros(1)), "extra"),
])
def test_bad_arrays_are_refused_naming_the_field(change, field):
    f = fields(sample())
    f = {name: np.array(value) for name, value in f.items()}
    change(f)
    with pytest.raises(PayloadError) as err:
        decode_views(archive(**f))
    assert err.value.field == field


def test_the_sender_checks_with_the_same_rules():
    views = sample()
    views.box[0, 0] = [1, 1, 2, 2]
    with pytest.raises(PayloadError, match=r"box\[0,0\]"):
        encode_views(views)
    with pytest.raises(PayloadError, match="scene_seed"):
        encode_views(SceneViews(True, *(getattr(sample(), n) for n in ("rgb", "box", "visible"))))
    with pytest.raises(PayloadError, match="rgb"):
        encode_views(SceneViews(1, [[0]], sample().box, sample().visible))


def test_garbage_pickles_and_bombs_are_refused(monkeypatch):
    for data in (b"", b"not a zip", encode_views(sample())[:-30]):
        with pytest.raises(PayloadError):
            decode_views(data)
    with pytest.raises(PayloadError, match="bytes"):
        decode_views("text")
    f = fields(sample())
    f["rgb"] = np.array([{"a": 1}], dtype=object)                 # a pickled array is never loaded
    with pytest.raises(PayloadError) as err:
        decode_views(archive(**f))
    assert err.value.field == "rgb"
    monkeypatch.setattr(views_module, "MAX_UNPACKED_BYTES", 2 << 20)     # (256 MiB by default)
    out = io.BytesIO()                                            # 3 MB of zeros, a few KB packed
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        for name in ("version", "scene_seed", "box", "visible"):
            z.writestr(f"{name}.npy", b"")
        with z.open("rgb.npy", "w", force_zip64=True) as member:
            chunk = bytes(1 << 20)
            for _ in range(3):
                member.write(chunk)
    with pytest.raises(PayloadError, match="unpacked"):
        decode_views(out.getvalue())
