"""The feature service: the teacher's salient features, computed from the robot's sensors.

- :mod:`.registry`: every feature (name, unit, range, function) and the freshness rule;
- :mod:`.laser`: the wall-sector geometry behind ``wall.left/right/front``;
- :mod:`.assembly`: pairs each tick's scan with that tick's state and detections;
- :mod:`.engine`: frames in simulation time and the demonstration lifecycle, no Zenoh;
- :mod:`.recording`: the feature log of one demonstration;
- :mod:`.service`: ``run(session, config, stop)`` on the bus; :mod:`.cli`: ``apprentice features``.
"""
