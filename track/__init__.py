"""dualgait.track: estimate a walk from silhouettes; also home of the ``dualgait`` command."""
