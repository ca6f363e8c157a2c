"""``armcal serve --demo``: the simulated 'paper' session with every method queued."""
from __future__ import annotations

from collections.abc import Callable

from calib_core.methods import algorithm_keys
from calib_core.runspec import Method, RunSpec
from calib_core.simulate.session import simulate

from sqlalchemy import select

from . import crud
from .core.db import session_factory
from .models import MeasurementSession
from .spec_rows import session_setup


def load_demo(enqueue: Callable[[str, int], None], seed: int = 0) -> list[int]:
    """Store the simulated session and queue all methods on it (``enqueue(kind, id)``); return the
    job ids. A second start finds the demo session already there and adds nothing (returns [])."""
    name = f"demo: simulated 'paper' preset (seed {seed})"
    with session_factory()() as db:
        if db.scalar(select(MeasurementSession.id).where(MeasurementSession.name == name)) is not None:
            return []
    dataset, truth = simulate("paper", seed=seed)
    spec = truth.run_spec
    with session_factory()() as db:
        crud.sync_builtin_robots(db)
        robot = crud.get_robot(db, ref=truth.robot.key)
        ms = crud.create_session(db, name=name, robot=robot, dataset=dataset, filename=None, setup=spec.setup)
        jobs = crud.create_jobs(db, session=ms, specs=[RunSpec(session_setup(ms), spec.split, Method(key))
                                                       for key in algorithm_keys()])
        ids = [job.id for job in jobs]
    for job_id in ids:
        enqueue("calibration", job_id)
    return ids
