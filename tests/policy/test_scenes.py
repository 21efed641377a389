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
    assert a.get(SEED) is first and a.stats == {"memory": 1, "disk": 0, "rendered": 1}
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
