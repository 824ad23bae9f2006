"""The flight computer as it runs: sensors, a state estimator, a control rate and a latency.

Between the controllers (the law) and the engines: planquad.avionics.flight_computer
wraps any law so that it is evaluated every N physics steps from measurements
(planquad.avionics.sensors) through an estimator (planquad.avionics.estimator), and
its command lands a whole number of physics steps later.
"""
