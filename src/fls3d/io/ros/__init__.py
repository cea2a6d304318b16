"""Building blocks of :mod:`fls3d.io.rosbag`: message types, fan images, sonar images, point clouds."""
