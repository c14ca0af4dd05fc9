"""The paper's four demonstrations, scripted, run end to end over Zenoh and scored.

``scenarios`` holds them as data, ``teacher`` drives one over the bus, ``orchestrate``
starts the services, ``score``/``baselines`` measure the result, ``figures`` and
``report`` write it down, ``cli`` is ``apprentice demo``.
"""
