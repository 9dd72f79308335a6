"""Monte Carlo campaigns (issue 9): many closed-loop runs, vectorised, on Dask, resumable.

- :func:`simulate_batch` runs R closed loops at once (numpy over runs) and measures every
  condition of Theorem 1 (docs/theory.md) as :func:`tubempc.sim.simulate` does;
- :mod:`~tubempc.sim.campaign.families` holds the scenario families (uniform, vertex-switching,
  slowly and quickly varying lam, adversarial) and the initial conditions;
- :mod:`~tubempc.sim.campaign.tracking` runs tracking designs under random piecewise-constant
  references (:func:`simulate_tracking_batch`, :func:`sample_references`);
- :func:`run_campaign` splits a campaign into chunks, runs them on a Dask cluster (a local one
  by default) and streams each chunk to a Parquet file as it finishes, so an interrupted
  campaign resumes where it stopped; :func:`summarise` and the plots read the folder back.
"""

from __future__ import annotations

from tubempc.sim.campaign.families import FAMILIES, make_sampler, sample_initial
from tubempc.sim.campaign.model import BatchModel, batch_model
from tubempc.sim.campaign.tracking import (
    TrackingBatchModel,
    sample_references,
    sample_tracking_initial,
    simulate_tracking_batch,
)
from tubempc.sim.campaign.vectorized import (
    CONDITIONS,
    MARGIN_CONDITIONS,
    BatchResult,
    BatchStep,
    simulate_batch,
)

__all__ = ["simulate_batch", "BatchResult", "BatchStep", "BatchModel", "batch_model",
           "CONDITIONS", "MARGIN_CONDITIONS", "FAMILIES", "make_sampler", "sample_initial",
           "run_campaign", "summarise", "CampaignConfig", "TrackingBatchModel",
           "simulate_tracking_batch", "sample_references", "sample_tracking_initial"]


def __getattr__(name: str):
    # The runner pulls in Dask and pyarrow (the optional `campaign` extra): import on demand.
    if name in ("run_campaign", "CampaignConfig"):
        from tubempc.sim.campaign import runner

        return getattr(runner, name)
    if name == "summarise":
        from tubempc.sim.campaign.summary import summarise

        return summarise
    raise AttributeError(name)
