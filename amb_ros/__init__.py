"""amb_ros: an active magnetic bearing test rig as a ROS 2 node network."""

#: The package's version (package.xml and setup.py give the same; a test keeps them equal).
__version__ = '0.1.0'
