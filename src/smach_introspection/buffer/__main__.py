"""``python -m smach_introspection.buffer``: a private redis-server until SIGINT/SIGTERM
(see ``server.main``)."""
import sys

from .server import main

sys.exit(main())
