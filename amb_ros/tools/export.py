"""CSV export of a bag: one file per JointState topic, one column per named channel."""

from pathlib import Path

import numpy as np

from ..core.bag import topics as T

ANGLES = ('theta', 'psi')


def unit(topic, field, name, force_law=False):
    """
    Return the unit of one column of a loop topic (``bag.topics.JOINT_LAYOUT``).

    Parameters
    ----------
    topic : str
        Absolute topic name.
    field : str
        ``position``, ``velocity`` or ``effort``.
    name : str
        Joint name (a coil, a DOF or a law state entry).
    force_law : bool
        The run's law commands forces (``voltage`` carries N).

    Returns
    -------
    str
        The unit, ``1`` for a dimensionless or unknown quantity.

    """
    angle = name in ANGLES
    dof = {'position': 'rad' if angle else 'm', 'velocity': 'rad/s' if angle else 'm/s'}
    table = {
        T.SENSORS: {'position': 'm', 'velocity': 'm/s', 'effort': 'A'},
        T.FLUX: {'position': 'Wb', 'effort': 'N'},
        T.VOLTAGE: {'effort': 'N' if force_law else 'V'},
        T.TRUTH_ROTOR: dict(dof, effort='N m' if angle else 'N'),
        T.TRUTH_COILS: {'position': 'Wb', 'effort': 'N'},
        T.SENSOR_INJECTION: {'position': dof['position']},
        T.REFERENCE: dict(dof, effort='rad/s^2' if angle else 'm/s^2'),
    }
    relative = topic.lstrip('/')
    if relative.startswith(T.SHADOW_PREFIX):
        relative = T.VOLTAGE
    return table.get(relative, {}).get(field, '1')


def quantity(topic, field, name, force_law=False):
    """
    Return what one column of a loop topic holds (``gap``, ``current``, ``flux``, ...).

    Parameters are those of ``unit``. A law state entry holds its ``value``; a topic of
    another tool keeps the JointState field's name.
    """
    angle = name in ANGLES
    table = {
        T.SENSORS: ('gap', 'gap_rate', 'current'),
        T.FLUX: ('flux', None, 'force'),
        T.VOLTAGE: (None, None, 'force' if force_law else 'voltage'),
        T.TRUTH_ROTOR: ('position', 'velocity', 'torque' if angle else 'force'),
        T.TRUTH_COILS: ('flux', None, 'force'),
        T.SENSOR_INJECTION: ('injection', None, None),
        T.REFERENCE: ('reference', 'reference_velocity', 'reference_acceleration'),
        T.CONTROLLER_STATE: ('value', None, None),
    }
    relative = topic.lstrip('/')
    if relative.startswith(T.SHADOW_PREFIX):
        relative = T.VOLTAGE
    names = table.get(relative)
    held = names[('position', 'velocity', 'effort').index(field)] if names else None
    return held or field


def column(topic, field, name, force_law=False):
    """Header of one column: ``sensors/A1.gap [m]``, ``truth/rotor/theta.torque [N m]``."""
    return (f'{topic.strip("/")}/{name}.{quantity(topic, field, name, force_law)} '
            f'[{unit(topic, field, name, force_law)}]')


def export_csv(data, folder):
    """
    Write ``<folder>/<topic>.csv`` for every JointState and wrench topic of a bag.

    Columns: ``stamp [s]``, ``bag_time [s]``, then one per joint and field present, named
    by topic, joint and what it holds, with its unit (``column``): ``sensors/A1.gap [m]``,
    ``sensors/A1.current [A]``, ``flux/A1.flux [Wb]``, ``truth/coils/A1.flux [Wb]``; a topic
    of another tool keeps the field's name (``other/j1.position [1]``).

    Returns
    -------
    list of Path
        The files written.

    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    force = data.custom.get('law_output') == 'force'
    written = []
    for topic, series in sorted(data.joints.items()):
        columns = [series.stamp_ns * 1e-9, series.bag_ns * 1e-9]
        header = ['stamp [s]', 'bag_time [s]']
        for field in ('position', 'velocity', 'effort'):
            values = getattr(series, field)
            if values.size:
                columns.extend(values.T)
                header.extend(column(topic, field, n, force) for n in series.names)
        path = folder / (topic.strip('/').replace('/', '__') + '.csv')
        np.savetxt(path, np.column_stack(columns), delimiter=',', header=','.join(header),
                   comments='', fmt='%.12g')
        written.append(path)
    for topic, (stamps, values) in sorted(data.wrenches.items()):
        path = folder / (topic.strip('/').replace('/', '__') + '.csv')
        header = ('stamp [s],force.x [N],force.y [N],force.z [N],torque.x [N m],'
                  'torque.y [N m],torque.z [N m]')
        np.savetxt(path, np.column_stack([stamps * 1e-9, values]), delimiter=',',
                   header=header, comments='', fmt='%.12g')
        written.append(path)
    return written
