"""The MCAP recorder: contract fields, Foxglove schemas, ordering, and a SIGKILLed writer."""
import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import jsonschema
import pytest
from mcap.reader import make_reader

from flighttest.recorder import Recorder, read_recording
from flighttest.schemas import TOPICS

FOXGLOVE_SCHEMAS = Path(__file__).resolve().parents[2] / "shared" / "data" / "foxglove-schemas"   # ../shared beside the repository


def _fix(lat):
    return {"frame_id": "wgs84", "latitude": lat, "longitude": 8.5, "altitude": 450.0,
            "position_covariance": [0.0] * 9, "position_covariance_type": 0}


def test_roundtrip_keeps_vehicle_time_and_contract_fields(tmp_path):
    path = tmp_path / "f.mcap"
    with Recorder(path) as rec:
        rec.metadata("flight", {"backend": "embedded", "speedup": 10})
        rec.attach("mission.plan", b'{"fileType": "Plan"}')
        rec.write("/vehicle/global_position", 1.5,
                  {"lat_deg": 47.1, "lon_deg": 8.5, "alt_amsl_m": 460.0, "alt_rel_m": float("nan")})
        rec.write("/vehicle/status_text", 2.25, {"level": 3, "message": "hi", "name": "px4",
                                                 "file": "", "line": 0})
        assert not rec.write("/vehicle/global_position", 1.0,
                             {"lat_deg": 0, "lon_deg": 0, "alt_amsl_m": 0, "alt_rel_m": 0})
        rec.close(outcome={"status": "completed", "reason": ""})
    with open(path, "rb") as f:  # a finished file has its summary: the seeking reader works
        reader = make_reader(f)
        got = [(c.topic, m.log_time) for _, c, m in reader.iter_messages()]
        assert reader.get_summary().statistics.message_count == 2
    recording = read_recording(path)
    zero = recording.utc_at_zero_ns   # log time is UTC: vehicle time plus the clock record's zero
    assert abs(zero + 1_500_000_000 - time.time_ns()) < 60e9
    assert got == [("/vehicle/global_position", zero + 1_500_000_000), ("/vehicle/status_text", zero + 2_250_000_000)]
    position = recording.topic("/vehicle/global_position")[0]
    assert position["t"] == 1.5 and position["alt_rel_m"] is None  # NaN -> null
    log = recording.topic("/vehicle/status_text")[0]
    stamp = zero + 2_250_000_000   # Foxglove's timestamp is the UTC log time
    assert log["timestamp"] == {"sec": stamp // 10**9, "nsec": stamp % 10**9}
    assert recording.attachments["mission.plan"] == b'{"fileType": "Plan"}'
    assert recording.metadata["flight"]["speedup"] == "10"
    assert recording.metadata["outcome"]["status"] == "completed"


@pytest.mark.parametrize("topic, name", [("/vehicle/location_fix", "LocationFix"),
                                         ("/vehicle/status_text", "Log")])
def test_foxglove_channels_validate_against_foxglove_schemas(tmp_path, topic, name):
    path = tmp_path / "f.mcap"
    payload = _fix(47.0) if name == "LocationFix" else {
        "level": 2, "message": "Takeoff detected", "name": "autopilot", "file": "", "line": 0}
    with Recorder(path) as rec:
        rec.write(topic, 12.345678901, payload)
    message = read_recording(path).topic(topic)[0]
    schema = json.loads((FOXGLOVE_SCHEMAS / f"{name}.json").read_text())
    jsonschema.validate(message, schema)
    assert TOPICS[topic]["title"] == schema["title"]


def test_every_schema_is_valid_json_schema():
    for schema in TOPICS.values():
        jsonschema.Draft202012Validator.check_schema(schema)


WRITER = """
import sys, time
from flighttest.recorder import Recorder
rec = Recorder(sys.argv[1], flush_interval_s=0.2)
rec.attach("mission.plan", b"{}")
i = 0
while True:
    rec.write("/vehicle/global_position", i * 0.01,
              {"lat_deg": 47.0 + i * 1e-6, "lon_deg": 8.5, "alt_amsl_m": 450.0, "alt_rel_m": 10.0})
    i += 1
    if i == 200:
        print("writing", flush=True)
    time.sleep(0.001)
"""


def test_sigkilled_recorder_leaves_a_readable_file(tmp_path):
    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "writing"
        time.sleep(1.0)  # several flush intervals
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    recording = read_recording(path)
    fixes = recording.topic("/vehicle/global_position")
    assert len(fixes) >= 200  # everything up to a flush that happened after "writing"
    times = recording.vehicle_times_ns("/vehicle/global_position")
    assert list(times) == sorted(times) and times[0] == 0
    assert all(math.isclose(f["t"], i * 0.01) for i, f in enumerate(fixes))
    assert recording.attachments == {"mission.plan": b"{}"}


def test_data_end_carries_the_data_sections_crc(tmp_path):
    """Foxglove's and mcap's readers check DataEnd's CRC when it is not 0 (not computed)."""
    import zlib
    from mcap.records import DataEnd, Footer
    from mcap.stream_reader import StreamReader
    from flighttest.recorder import Recorder
    path = tmp_path / "crc.mcap"
    with Recorder(path) as rec:
        rec.write("/flight/event", 1.0, {"event": "connected", "detail": ""})
        rec.close(outcome={"status": "completed", "reason": ""})
    records = list(StreamReader(path.open("rb")).records)
    footer = next(r for r in records if isinstance(r, Footer))
    data_end = next(r for r in records if isinstance(r, DataEnd))
    data = path.read_bytes()
    assert data_end.data_section_crc != 0
    assert data_end.data_section_crc == zlib.crc32(data[:footer.summary_start - 13])   # DataEnd is 13 bytes
