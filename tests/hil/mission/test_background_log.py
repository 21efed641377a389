"""The daemon's log writer thread: calls land in order in a real MCAP file; a bad record is counted
and logged while the calls after it still land (the mission must not stop for a record)."""
from hil.mission.daemon import BackgroundLog, MissionResult
from logs.reader import read_log
from logs.writer import MissionLog


def test_calls_land_in_order_and_a_bad_one_is_counted_not_raised(tmp_path, caplog):
    path = tmp_path / "m.mcap"
    result = MissionResult(path)
    with MissionLog(path) as mlog:
        blog = BackgroundLog(mlog, result)
        for i in range(5):
            blog.log(i * 1_000_000_000, f"line {i}")
            if i == 2:
                blog.log(-5, "a negative time")                # refused by logs.records
        blog.drain()
    lines = [m["message"] for _, m in read_log(path, topics=("/log",)).messages["/log"]]
    assert lines == [f"line {i}" for i in range(5)]
    assert result.log_errors == 1 and result.log_write_s > 0
    assert any("mission log: log failed" in r.getMessage() for r in caplog.records)
