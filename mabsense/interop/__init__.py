"""What the adapters to other toolkits share; none of it needs gymnasium or pomdp-py.

* ``mabsense.interop.cells`` — a problem as per-cell matrices and the draws of the
  hidden truth and the sensor (the one module that knows cells are binary today);
* ``mabsense.interop.oracle`` — Q*_T(b, a), V*_T(b) and the optimal set, certified, and
  an episode's regret.

The adapters: ``mabsense.gym`` (a Gymnasium environment, extra ``gym``) and
``mabsense.pomdp`` (pomdp-py models, extra ``pomdp``).
"""
