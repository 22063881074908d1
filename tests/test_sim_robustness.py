"""The embedded SITL refuses what would crash it, and says why it died: a mission item
with a NaN altitude or an off-globe position is rejected at upload (the simulator keeps
running), a NaN parameter value is refused, and a simulator that ends leaves its stderr
in a log whose last line the liveness probe quotes."""
import math
import socket

import pytest
from pymavlink import mavutil

from flighttest.backends import simulator_log
from flighttest.sim import SimConfig, SitlError, SitlProcess, start_sitl

HOME = (47.397742, 8.545594, 488.0)


def config(**kwargs) -> SimConfig:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return SimConfig(home_lat_deg=HOME[0], home_lon_deg=HOME[1], home_amsl_m=HOME[2], port=port,
                     speedup=20.0, **kwargs)


def _upload(gcs, items) -> int:
    """Upload `items` (seq, command, lat, lon, z) over the mission protocol; the ACK type."""
    gcs.mav.mission_count_send(1, 1, len(items), 0)
    while True:
        m = gcs.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], blocking=True, timeout=10)
        assert m is not None, "no answer to the upload"
        if m.get_type() == "MISSION_ACK":
            return m.type
        seq, command, lat, lon, z = items[m.seq]
        gcs.mav.mission_item_int_send(1, 1, seq, 0, command, int(seq == 0), 1, 0.0, 1.0, 0.0, math.nan,
                                      round(lat * 1e7), round(lon * 1e7), z, 0)


@pytest.mark.parametrize("bad, result, words", [
    ((16, HOME[0], HOME[1], math.nan), "MAV_MISSION_INVALID_PARAM7", "altitude nan"),
    ((22, HOME[0], HOME[1], math.inf), "MAV_MISSION_INVALID_PARAM7", "altitude inf"),
    ((16, 95.0, HOME[1], 520.0), "MAV_MISSION_INVALID_PARAM5_X", "latitude 95.0"),
])
def test_an_unflyable_item_is_rejected_and_the_simulator_lives_on(bad, result, words):
    cfg = config()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{cfg.port}", source_system=255, dialect="common")
    try:
        with start_sitl(cfg) as sitl:
            assert gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=10) is not None
            good = (16, HOME[0] + 1e-4, HOME[1], 520.0)
            ack = _upload(gcs, [(0, *good), (1, *bad), (2, *good)])
            assert ack == getattr(mavutil.mavlink, result)
            text = gcs.recv_match(type="STATUSTEXT", blocking=True, timeout=10)
            assert text.text == f"Mission rejected: item 1 {words}"
            # Still alive and still taking a good mission.
            assert _upload(gcs, [(0, *good), (1, *good)]) == mavutil.mavlink.MAV_MISSION_ACCEPTED
            assert sitl.alive
    finally:
        gcs.close()


def test_a_nan_parameter_value_is_refused():
    cfg = config()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{cfg.port}", source_system=255, dialect="common")
    try:
        with start_sitl(cfg) as sitl:
            assert gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=10) is not None
            gcs.mav.param_set_send(1, 1, b"MPC_XY_CRUISE", math.nan, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
            value = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=10)
            assert value.param_id == "MPC_XY_CRUISE" and value.param_value == pytest.approx(5.0)
            assert gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=10) is not None and sitl.alive
    finally:
        gcs.close()


def test_a_simulator_that_ends_is_described_with_its_log(tmp_path):
    log = simulator_log(tmp_path / "flight.mcap")
    assert log == tmp_path / "flight.sim.log"
    sitl = SitlProcess(config(), log_path=log).start()
    assert sitl.exit_reason() is None
    sitl.kill()
    reason = sitl.exit_reason()
    assert reason.startswith("SITL process killed by signal 9") and str(log) in reason
    sitl.stop()
    assert log.exists()


def test_a_simulator_that_cannot_start_leaves_its_error_in_the_log(tmp_path):
    log = tmp_path / "bad.sim.log"
    # The simulator refuses a configuration it cannot run: an unknown vehicle (built past
    # SimConfig's own check, as a hand-written command line would be).
    cfg = config()
    object.__setattr__(cfg, "vehicle", "no-such-vehicle")
    with pytest.raises(SitlError, match="vehicle"):
        SitlProcess(cfg, log_path=log).start()
    assert "no-such-vehicle" in log.read_text()
