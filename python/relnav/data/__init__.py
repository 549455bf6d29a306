"""Packaged data: engine configurations for known datasets (``icra2018.yaml``)."""
