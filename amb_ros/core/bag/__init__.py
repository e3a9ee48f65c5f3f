"""rosbag2 bags <-> numpy: fast CDR codecs, the run writer and the analysis reader."""
