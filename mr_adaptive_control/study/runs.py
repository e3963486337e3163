"""
One run of a study, computed wherever it is sent: a Dask worker or this process.

:func:`execute` takes the run's RunSpec and its ground motion (the record travels with the
run: no file is read here), runs the offline closed loop and returns the run's raw response
measures (:func:`criteria.response_measures`). A run that raises returns its error instead,
so one bad run never ends a study. With ``bag_dir`` the run is also recorded as a rosbag2
bag there (on the machine that computes it).
"""

import os
import time
import traceback

from mr_adaptive_control import scenario
from mr_adaptive_control.study import criteria


def execute(spec, motion, story_heights, bag_dir=None):
    """
    Return {'key', 'measures', 'error', 'seconds'} of the run ``spec`` on ``motion``.

    ``measures`` is None when the run raised; ``error`` then says what (one line, with the
    place in the code it came from). ``seconds`` is the wall time the run took.
    """
    started = time.perf_counter()
    try:
        values = dict(spec.values)
        if spec.noise:
            values.update(scenario.noise_levels(spec.noise, values, motion, spec.dt))
        plant, result = scenario.run_values(spec.strategy, values, spec.duration, spec.dt,
                                            motion)
        measures = criteria.response_measures(result, plant.structure.masses, story_heights,
                                              plant.damper.v_max)
        if bag_dir is not None:
            _record(spec, values, result, bag_dir)
        error = None
    except Exception as exc:            # a run's failure is a result of the study
        where = traceback.extract_tb(exc.__traceback__)[-1]
        measures = None
        error = (f'{type(exc).__name__}: {exc} ({os.path.basename(where.filename)}:'
                 f'{where.lineno})')
    return {'key': spec.key, 'measures': measures, 'error': error,
            'seconds': time.perf_counter() - started}


def _record(spec, values, result, bag_dir):
    # here, not at the top: the bag writer takes the topic contract, and only --bags needs it
    from mr_adaptive_control.bag.offline import write_run_bag
    write_run_bag(result, values, spec.strategy, bag_dir,
                  name=f'{spec.index:06d}-{spec.strategy}-{spec.key[:8]}',
                  custom_data={f'study.{k}': v for k, v in spec.labels().items()})
