"""
Studies at scale: any strategy x damper x record suite x variant, from one study file.

``spec`` reads and checks a study file and lists its runs; ``records`` loads the ground
motions; ``runs`` executes one run (on any machine: the record travels with it); ``engine``
runs a study serially or on Dask; ``store`` keeps the results resumable; ``criteria`` and
``report`` turn them into the benchmark problems' evaluation criteria, a summary and figures;
``command`` is ``mrac study``. No module here imports rclpy.
"""
