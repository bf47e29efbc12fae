"""Reference motion: marker, keypoint and joint-angle data retargeted to MS-Human-700 clips."""
