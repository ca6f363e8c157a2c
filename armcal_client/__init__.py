"""A Python client for the ArmCal service, for lab scripts (httpx; typed results).

>>> from armcal_client import ArmCal
>>> with ArmCal("http://127.0.0.1:8000", token=None) as api:
...     session = api.upload("session.csv", name="cell 3", tool=(0, 0, 118))
...     jobs = api.submit(session.id, ["lm", "ann"], seed=0)
...     done = api.wait(jobs, progress=print)
...     table = api.compare(done)              # table.verdict: "best", or "tied" (table.tied_job_ids)
...     api.download_model(table.leader_job_id, "model.json")
...     joints = api.compensate(table.leader_job_id, targets=[[400, 0, 500]])

Lengths are mm and angles degrees, as everywhere at ArmCal's edges.
"""
from .client import (ArmCal, ArmCalError, Compare, CompareRow, Compensation, Job, JobFailed, ProgramFilter, Result,
                     Session, Validation)

__all__ = ["ArmCal", "ArmCalError", "JobFailed", "Session", "Job", "Result", "Compare", "CompareRow",
           "Compensation", "Validation", "ProgramFilter"]
