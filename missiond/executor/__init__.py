"""The motion executor (reference paper, "Motion Executor"): fly a 6-D plan in tether
coordinates relative to the top of a contact stack.

``config`` (its parameters), ``core`` (``ExecutorCore``: pure and synchronous, one reading in,
one ``ExecutorCommand`` out), built from ``sensing`` (the reading filter), ``estimate`` (the
position and the contact stack, with ``contacts`` over the map's edges), ``path`` (what to steer
at) and ``control`` (the control laws); ``loop`` (``Steering``: the one control step that turns a
reading into a vehicle command, used by the daemon, ``run_executor`` and ``simulated``);
``simulated`` (``fly_simulated``: a flight on the simulated world's clock) and ``runlog`` (plans
flown in the simulated world, scored, logged).
"""
