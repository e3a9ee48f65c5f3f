"""Topic names, message types and field layout of the loop's topics."""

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
CONTROLLER_STATE = 'controller/state'
SHADOW_PREFIX = 'controller/shadow/'

FIELDS = ('position', 'velocity', 'effort')

#: Lockstep: samples the disturbance node publishes ahead of the plant's ``/clock``.
DISTURBANCE_LEAD = 2
#: The topics that carry one message per sample of a run (``/clock``, ``/diagnostics`` and
#: ``controller/active_law`` do not); the disturbance node's two run ``DISTURBANCE_LEAD``
#: samples ahead.
PER_SAMPLE_TOPICS = (SENSORS, FLUX, VOLTAGE, TRUTH_ROTOR, TRUTH_COILS, REFERENCE,
                     CONTROLLER_STATE, DISTURBANCE, SENSOR_INJECTION)
LEAD_TOPICS = (DISTURBANCE, SENSOR_INJECTION)

# Which quantity each JointState field of a loop topic carries (None: the field is empty),
# and whether the joints are the coils, the DOFs or the law state entries. The one table the
# nodes, the simulator, the writer, the reader, the metrics and the plots share.
JOINT_LAYOUT = {
    SENSORS: ('coils', ('gaps', 'gap_rates', 'currents')),              # m, m/s, A
    FLUX: ('coils', ('flux_est', None, 'force_est')),                   # Wb, N
    VOLTAGE: ('coils', (None, None, 'voltage')),                        # V (ideal force: N)
    TRUTH_ROTOR: ('dofs', ('q', 'qd', 'Q')),                            # m|rad, /s, N|N m
    TRUTH_COILS: ('coils', ('flux', None, 'force')),                    # Wb, N
    SENSOR_INJECTION: ('dofs', ('injection', None, None)),              # m or rad
    REFERENCE: ('dofs', ('reference', 'reference_velocity',             # m|rad, /s, /s^2
                         'reference_acceleration')),
    CONTROLLER_STATE: ('state', ('law_state', None, None)),             # per entry
}

QUANTITIES = {quantity: (topic, FIELDS[k]) for topic, (_, fields) in JOINT_LAYOUT.items()
              for k, quantity in enumerate(fields) if quantity}

LOOP_TOPICS = {
    SENSORS: JOINT_STATE, FLUX: JOINT_STATE, VOLTAGE: JOINT_STATE, TRUTH_ROTOR: JOINT_STATE,
    TRUTH_COILS: JOINT_STATE, DISTURBANCE: WRENCH, SENSOR_INJECTION: JOINT_STATE,
    REFERENCE: JOINT_STATE, ACTIVE_LAW: STRING, CONTROLLER_STATE: JOINT_STATE,
    '/diagnostics': DIAGNOSTICS,
}


def bag_topic(name):
    """Absolute topic name as it appears in a bag (relative names resolve to ``/``)."""
    return name if name.startswith('/') else '/' + name
