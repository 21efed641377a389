"""logs.live: the log's channels served live by foxglove-sdk's WebSocket server, read by a real
WebSocket client speaking the Foxglove protocol; the same JSON as in the file."""
import json
import threading
import time

from logs.live import LiveView
from logs.schemas import CHANNELS
from logs.writer import MissionLog
from tests.logs.foxglove_client import watch


def test_every_channel_is_advertised_and_messages_arrive_as_written(tmp_path):
    live = LiveView(port=0)
    try:
        out = {}

        def client():
            out["adv"], out["got"] = watch(f"ws://127.0.0.1:{live.port}", ["/log", "/policy/step"], 10.0,
                                           until=lambda r: len(r["/log"]) >= 3)

        t = threading.Thread(target=client)
        t.start()
        time.sleep(1.0)                               # the client connects and subscribes
        with MissionLog(tmp_path / "m.mcap", mirror=live) as mlog:
            for i in range(3):
                mlog.log((i + 1) * 1_000_000_000, f"line {i}")
                time.sleep(0.1)
        t.join()
    finally:
        live.close()
    adv, got = out["adv"], out["got"]
    assert set(adv) == set(CHANNELS)
    for topic, spec in CHANNELS.items():
        assert adv[topic]["encoding"] == "json" and adv[topic]["schemaName"] == spec.schema_name
        assert json.loads(adv[topic]["schema"]) == spec.schema
    assert [json.loads(m)["message"] for m in got["/log"]] == ["line 0", "line 1", "line 2"]
    assert live.published["/log"] == 3
