"""Topic names and message types of the loop (the contract of ``shared/interfaces.md``)."""

JOINT_STATE = 'sensor_msgs/msg/JointState'
WRENCH = 'geometry_msgs/msg/WrenchStamped'
STRING = 'std_msgs/msg/String'
DIAGNOSTICS = 'diagnostic_msgs/msg/DiagnosticArray'
CLOCK = 'rosgraph_msgs/msg/Clock'
PARAMETER_EVENT = 'rcl_interfaces/msg/ParameterEvent'

SENSORS = 'sensors'
FLUX = 'flux'
VOLTAGE = 'voltage'
TRUTH_ROTOR = 'truth/rotor'
TRUTH_COILS = 'truth/coils'
DISTURBANCE = 'disturbance'
SENSOR_INJECTION = 'sensor_injection'
REFERENCE = 'reference'
ACTIVE_LAW = 'controller/active_law'
SHADOW_PREFIX = 'controller/shadow/'

LOOP_TOPICS = {
    SENSORS: JOINT_STATE, FLUX: JOINT_STATE, VOLTAGE: JOINT_STATE, TRUTH_ROTOR: JOINT_STATE,
    TRUTH_COILS: JOINT_STATE, DISTURBANCE: WRENCH, SENSOR_INJECTION: JOINT_STATE,
    REFERENCE: JOINT_STATE, ACTIVE_LAW: STRING, '/diagnostics': DIAGNOSTICS,
}


def bag_topic(name):
    """Absolute topic name as it appears in a bag (relative names resolve to ``/``)."""
    return name if name.startswith('/') else '/' + name
