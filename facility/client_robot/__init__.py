"""The client's side of the lab (issue 12): the second KUKA carrying the client mockup through
a flange F/T sensor (mockup.py builds it into the lab, rig.py runs it every cycle, config.py
is its scenario block ``facility.client_robot``)."""
