"""The closed loop: planners against a hidden truth over whole missions.

``loop`` (:func:`~mabsense.fast.simulate.loop.simulate`, the Trajectory; any registered
planner, the baselines pi_G and the random policy of fast/search/baselines.py included),
``episodes`` (episodes as resumable store records, local and Dask workers),
``summary`` (means, 95% intervals, paired differences), ``report`` (markdown and
figures), ``animation`` (the GIF of one episode), ``study`` (the paper's domain in
closed loop, for ``mabsense reproduce``) and ``cli`` (``mabsense simulate``); the
loop's own cost is a benchmark (fast/experiments/bench/loop.py).
"""
