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


def export_csv(data, folder):
    """
    Write ``<folder>/<topic>.csv`` for every JointState and wrench topic of a bag.

    Columns: ``stamp [s]``, ``bag_time [s]``, then ``<name>.position [unit]``,
    ``<name>.velocity [unit]``, ``<name>.effort [unit]`` for each joint and field present
    (``unit``: ``1`` for a law state entry or a topic of another tool).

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
                header.extend(f'{n}.{field} [{unit(topic, field, n, force)}]'
                              for n in series.names)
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
