"""The launch room: every way of starting a stack of services.

``launcher`` builds every service's argv in one place (:class:`launcher.Launch`);
``up`` runs them as supervised child processes (``supervisor``); ``orchestrate`` starts
one scenario run's services for the demo, as processes or (``inprocess``) as threads.
"""
