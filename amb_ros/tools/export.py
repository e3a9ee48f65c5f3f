"""CSV export of a bag: one file per JointState topic, one column per named channel."""

from pathlib import Path

import numpy as np


def export_csv(data, folder):
    """
    Write ``<folder>/<topic>.csv`` for every JointState and wrench topic of a bag.

    Columns: ``stamp_s``, ``bag_time_s``, then ``<name>.position``, ``<name>.velocity``,
    ``<name>.effort`` for each joint and field present.

    Returns
    -------
    list of Path
        The files written.

    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for topic, series in sorted(data.joints.items()):
        columns = [series.stamp_ns * 1e-9, series.bag_ns * 1e-9]
        header = ['stamp_s', 'bag_time_s']
        for field in ('position', 'velocity', 'effort'):
            values = getattr(series, field)
            if values.size:
                columns.extend(values.T)
                header.extend(f'{n}.{field}' for n in series.names)
        path = folder / (topic.strip('/').replace('/', '__') + '.csv')
        np.savetxt(path, np.column_stack(columns), delimiter=',', header=','.join(header),
                   comments='', fmt='%.12g')
        written.append(path)
    for topic, (stamps, values) in sorted(data.wrenches.items()):
        path = folder / (topic.strip('/').replace('/', '__') + '.csv')
        header = 'stamp_s,force.x,force.y,force.z,torque.x,torque.y,torque.z'
        np.savetxt(path, np.column_stack([stamps * 1e-9, values]), delimiter=',',
                   header=header, comments='', fmt='%.12g')
        written.append(path)
    return written
