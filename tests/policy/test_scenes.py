"""Scene supply: rendered once, then from memory or the disk cache; a damaged cache entry is rendered again."""
import numpy as np
import pytest

from perception.world import seeds
from policy.scenes import SceneSupply, training_pool

SEED = int(seeds.TRAIN_SEEDS[0])


def test_memory_disk_and_damaged_cache(tmp_path):
    a = SceneSupply(84, memory_scenes=2, cache_dir=tmp_path)
    first = a.get(SEED)
    assert first.rgb.shape == (180, 84, 84, 3) and first.box.shape == (180, 4)
    assert a.get(SEED) is first and a.stats == {"memory": 1, "disk": 0, "rendered": 1, "stale": 0}
    b = SceneSupply(84, cache_dir=tmp_path)                   # a new process: from disk, same arrays
    again = b.get(SEED)
    assert b.stats["disk"] == 1 and b.stats["rendered"] == 0
    assert np.array_equal(again.rgb, first.rgb) and np.array_equal(again.box, first.box, equal_nan=True)
    (tmp_path / "84px" / f"{SEED}.npz").write_bytes(b"not an npz")
    c = SceneSupply(84, cache_dir=tmp_path)
    assert np.array_equal(c.get(SEED).rgb, first.rgb) and c.stats["rendered"] == 1


def test_training_pool_is_training_seeds_only():
    pool = training_pool(50)
    assert all(int(s) in seeds.TRAIN_SEEDS for s in pool) and len(set(pool.tolist())) == 50
    with pytest.raises(ValueError, match="n_train_scenes"):
        training_pool(0)


def test_a_cache_entry_of_another_world_version_is_rebuilt(tmp_path, monkeypatch):
    import policy.scenes as scenes_mod
    from perception.world.version import world_version

    assert len(world_version()) == 16 and int(world_version(), 16) >= 0
    a = SceneSupply(84, cache_dir=tmp_path)
    first = a.get(SEED)
    path = tmp_path / "84px" / f"{SEED}.npz"
    with np.load(path) as z:
        assert str(z["version"]) == world_version()
    monkeypatch.setattr(scenes_mod, "world_version", lambda: "0123456789abcdef")   # the world's code changed
    b = SceneSupply(84, cache_dir=tmp_path)
    again = b.get(SEED)
    assert b.stats == {"memory": 0, "disk": 0, "rendered": 1, "stale": 1}
    assert np.array_equal(again.rgb, first.rgb)
    with np.load(path) as z:                                   # the entry was rewritten under the new version
        assert str(z["version"]) == "0123456789abcdef"
    c = SceneSupply(84, cache_dir=tmp_path)
    c.get(SEED)
    assert c.stats["disk"] == 1 and c.stats["stale"] == 0


def test_world_version_follows_the_world_code(monkeypatch, tmp_path):
    import perception.world.version as version

    before = version.world_version()
    fake = tmp_path / "extra_world_module.py"
    fake.write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(version, "WORLD_MODULES", version.WORLD_MODULES + ("extra_world_module",))
    version.world_version.cache_clear()
    try:
        changed = version.world_version()
        fake.write_text("X = 2\n")
        version.world_version.cache_clear()
        assert len({before, changed, version.world_version()}) == 3
    finally:
        version.world_version.cache_clear()
