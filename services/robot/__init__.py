"""The robot service: the MuJoCo world of ``sim/`` on the Zenoh bus (``apprentice robot``)."""
