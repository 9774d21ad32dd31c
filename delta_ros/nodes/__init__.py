"""The node classes; each module has main() for `delta-ros node NAME`."""
