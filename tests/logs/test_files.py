"""atomic_write: the whole file or the old one, never half; readable by all."""
import stat

import numpy as np
import pytest

from logs.files import atomic_write


def test_bytes_and_writer_and_mode(tmp_path):
    p = atomic_write(tmp_path / "sub" / "a.bin", b"hello")
    assert p.read_bytes() == b"hello" and stat.S_IMODE(p.stat().st_mode) == 0o644
    atomic_write(tmp_path / "b.npz", lambda f: np.savez_compressed(f, x=np.arange(3)))
    with np.load(tmp_path / "b.npz") as z:
        assert z["x"].tolist() == [0, 1, 2]


def test_a_failing_writer_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "c.json"
    target.write_text("old")

    def fail(f):
        f.write(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        atomic_write(target, fail)
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["c.json"]
