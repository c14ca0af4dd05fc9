"""The Rerun mirror: ``apprentice mirror`` draws a robot's run, live, on a ``sim_time`` timeline.

Modules: :mod:`~services.mirror.service` (``run(session, config, stop)``, the Zenoh side),
:mod:`~services.mirror.cli` (``main(argv)``), :mod:`~services.mirror.core` (``Mirror``:
messages to scenes), :mod:`~services.mirror.scene` (what is drawn for one robot),
:mod:`~services.mirror.squares` (boundary squares on the path),
:mod:`~services.mirror.drawing` (geometry), :mod:`~services.mirror.blueprint` (layout),
:mod:`~services.mirror.outputs` (file, served, connected or spawned viewer),
:mod:`~services.mirror.readback` (read a ``.rrd`` back, for tests and tools).

Entity paths (``<robot>`` is the robot id; times are the messages' sim seconds):

==================================  ===============  ==========================================
entity                              archetype        what
==================================  ===============  ==========================================
``/<robot>/map/walls``              LineStrips2D     walls, as thick as they are (static)
``/<robot>/map/obstacles``          Ellipses2D       round obstacles (static)
``/<robot>/map/objects``            Boxes2D          boxes in their color, labelled by id (static)
``/<robot>/map/bounds``             LineStrips2D     drivable rectangle (static)
``/<robot>/robot``                  Arrows2D         pose: position and heading
``/<robot>/path``                   LineStrips2D     driven path, a segment per 5 cm (the
                                                     blueprint shows all up to the cursor)
``/<robot>/plan``                   LineStrips2D     planned path still to drive
``/<robot>/waypoints``              Points2D         pending waypoints, numbered 1..n
``/<robot>/boundaries``             Boxes2D          numbered black hollow squares where the
                                                     robot was at each boundary's time (the
                                                     paper's Figure 1); at time t, the set of
                                                     the demonstration's boundaries up to t;
                                                     cleared when a demonstration starts
``/<robot>/scan``                   Points2D         laser hits, world frame
``/<robot>/detections``             Points2D         objects seen, world frame, their color
``/<robot>/gripper/open``           Scalars          1 open, 0 closed (steps, on change)
``/<robot>/gripper/raised``         Scalars          1 raised, 0 lowered (steps, on change)
``/<robot>/gripper/state``          TextLog          a line when the gripper changes
``/<robot>/features/<name>``        Scalars          the feature's values (gap where None)
``/<robot>/candidates/<name>``      Scalars          candidate markers on that series
``/<robot>/boundary_marks/<name>``  Scalars          boundary markers on that series
``/<robot>/events``                 TextLog          demonstration started/ended, boundaries,
                                                     the segmentation summary
==================================  ===============  ==========================================
"""
