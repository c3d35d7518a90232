"""Command-line tools: thin callers of :mod:`navprop_ros.core`."""
