"""The rclpy nodes (thin wrappers over the ROS-free core).

Every node process imports this package first (``ros2 run mpc_landing <node>`` and ``python
-m mpc_landing.nodes.<node>`` alike), so the BLAS thread pool is limited here, before numpy
is imported: the matrices are small (at most 200 x 200) and a multi-threaded OpenBLAS only
adds threads that spin between calls. Measured: an ``mpc_controller`` process started
without this used about 90 % of a core during a real-time flight (its OpenBLAS thread alone
3.9 CPU-s in 10 s), the state it answered went stale and the mission ended in
FAILSAFE_HOLD; with one thread, about 20 %. An explicit setting in the environment wins.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
