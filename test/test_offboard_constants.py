"""The MAVLink/PX4 constants of core.flight.offboard against pymavlink's own copies."""

from pymavlink import mavutil
from pymavlink.dialects.v20 import common

from mpc_landing.core.flight import offboard as ob


def test_common_constants_are_pymavlinks():
    for name in ("MAV_TYPE_QUADROTOR", "MAV_TYPE_GCS", "MAV_TYPE_ONBOARD_CONTROLLER",
                 "MAV_AUTOPILOT_PX4", "MAV_MODE_FLAG_SAFETY_ARMED",
                 "MAV_MODE_FLAG_CUSTOM_MODE_ENABLED", "MAV_STATE_STANDBY", "MAV_STATE_ACTIVE",
                 "MAV_CMD_DO_SET_MODE", "MAV_CMD_COMPONENT_ARM_DISARM", "MAV_RESULT_ACCEPTED",
                 "MAV_RESULT_DENIED"):
        assert getattr(ob, name) == getattr(common, name), name
    assert ob.TYPE_MASK_ATTITUDE_THRUST == 7           # the three body rates ignored
    for value, short in ob.LANDED_STATE_NAMES.items():
        assert common.enums["MAV_LANDED_STATE"][value].name == f"MAV_LANDED_STATE_{short}"


def test_px4_custom_modes_kept_local_equal_mavutils():
    assert ob.PX4_MAIN_POSCTL == mavutil.PX4_CUSTOM_MAIN_MODE_POSCTL
    assert ob.PX4_MAIN_AUTO == mavutil.PX4_CUSTOM_MAIN_MODE_AUTO
    assert ob.PX4_MAIN_OFFBOARD == mavutil.PX4_CUSTOM_MAIN_MODE_OFFBOARD
    assert ob.PX4_SUB_AUTO_LAND == mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LAND
    for main, name in ob._MAIN_NAMES.items():
        assert getattr(mavutil, f"PX4_CUSTOM_MAIN_MODE_{name}") == main
    for sub, name in ob._AUTO_SUB_NAMES.items():
        assert getattr(mavutil, f"PX4_CUSTOM_SUB_MODE_AUTO_{name}") == sub
    # custom_mode() / mode_name() against mavutil's PX4 mode table (base, main, sub).
    for name, (_base, main, sub) in mavutil.px4_map.items():
        if name in ("OFFBOARD", "POSCTL", "LAND"):
            assert ob.decode_custom_mode(ob.custom_mode(main, sub)) == (main, sub)
    assert ob.mode_name(ob.custom_mode(*mavutil.px4_map["OFFBOARD"][1:])) == "OFFBOARD"
    assert ob.mode_name(ob.custom_mode(*mavutil.px4_map["LAND"][1:])) == "AUTO.LAND"
    # PX4 Commander: param2 == 21196 forces the disarm (not in pymavlink; MAVLink's
    # MAV_CMD_COMPONENT_ARM_DISARM description names the same number).
    assert ob.FORCE_DISARM_MAGIC == 21196.0
    assert "21196" in common.enums["MAV_CMD"][common.MAV_CMD_COMPONENT_ARM_DISARM].param[2]
